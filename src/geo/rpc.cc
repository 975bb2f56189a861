#include "geo/rpc.h"

#include <Eigen/LU>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "geo/wgs84.h"
#include "util/error.h"

namespace satsplat::geo {
namespace {

// Terms of the RPC00B cubic and their derivatives with respect to (L, P, H).
struct Terms {
  std::array<double, 20> t;
  std::array<double, 20> dl, dp, dh;
};

Terms EvalTerms(double l, double p, double h) {
  Terms r;
  r.t = {1,         l,         p,         h,         l * p,     l * h,     p * h,
         l * l,     p * p,     h * h,     p * l * h, l * l * l, l * p * p, l * h * h,
         l * l * p, p * p * p, p * h * h, l * l * h, p * p * h, h * h * h};
  r.dl = {0, 1, 0, 0, p, h, 0, 2 * l, 0, 0, p * h, 3 * l * l, p * p, h * h, 2 * l * p, 0, 0, 2 * l * h, 0, 0};
  r.dp = {0, 0, 1, 0, l, 0, h, 0, 2 * p, 0, l * h, 0, 2 * l * p, 0, l * l, 3 * p * p, h * h, 0, 2 * p * h, 0};
  r.dh = {0, 0, 0, 1, 0, l, p, 0, 0, 2 * h, p * l, 0, 0, 2 * l * h, 0, 0, 2 * p * h, l * l, p * p, 3 * h * h};
  return r;
}

double Dot(const RpcPolynomial& c, const std::array<double, 20>& t) {
  double s = 0;
  for (int i = 0; i < 20; ++i) s += c[i] * t[i];
  return s;
}

std::string FormatCoeffs(const RpcPolynomial& c) {
  std::ostringstream ss;
  ss.precision(17);
  for (int i = 0; i < 20; ++i) ss << (i ? " " : "") << c[i];
  return ss.str();
}

double ParseNumber(const std::map<std::string, std::string>& md, const std::string& key) {
  const auto it = md.find(key);
  if (it == md.end()) Fail("RPC metadata has no {}", key);
  const std::string& s = it->second;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  while (end && *end && std::isspace(static_cast<unsigned char>(*end))) ++end;
  if (end == s.c_str() || (end && *end) || !std::isfinite(v))
    Fail("RPC metadata {} is not a number: '{}'", key, s);
  return v;
}

RpcPolynomial ParseCoeffs(const std::map<std::string, std::string>& md, const std::string& key) {
  const auto it = md.find(key);
  if (it == md.end()) Fail("RPC metadata has no {}", key);
  std::istringstream ss(it->second);
  std::vector<std::string> words;
  for (std::string w; ss >> w;) words.push_back(w);
  if (words.size() != 20) Fail("RPC metadata {} must hold 20 numbers, it holds {} values", key, words.size());
  RpcPolynomial c{};
  for (int i = 0; i < 20; ++i) {
    const std::string& w = words[std::size_t(i)];
    char* end = nullptr;
    c[i] = std::strtod(w.c_str(), &end);  // reads "nan" and "inf" too, told apart below
    if (end == w.c_str() || *end) Fail("RPC metadata {}: value {} of 20 is not a number: '{}'", key, i + 1, w);
    if (!std::isfinite(c[i])) Fail("RPC metadata {}: value {} of 20 is not finite: '{}'", key, i + 1, w);
  }
  return c;
}

}  // namespace

Eigen::Vector2d RpcModel::Project(const Eigen::Vector3d& llh) const {
  const double l = (llh.x() - lon_offset) / lon_scale;
  const double p = (llh.y() - lat_offset) / lat_scale;
  const double h = (llh.z() - alt_offset) / alt_scale;
  const Terms t = EvalTerms(l, p, h);
  const double col = Dot(col_num, t.t) / Dot(col_den, t.t) * col_scale + col_offset;
  const double row = Dot(row_num, t.t) / Dot(row_den, t.t) * row_scale + row_offset;
  return {col, row};
}

Eigen::Matrix<double, 2, 3> RpcModel::ProjectJacobian(const Eigen::Vector3d& llh) const {
  const double l = (llh.x() - lon_offset) / lon_scale;
  const double p = (llh.y() - lat_offset) / lat_scale;
  const double h = (llh.z() - alt_offset) / alt_scale;
  const Terms t = EvalTerms(l, p, h);
  Eigen::Matrix<double, 2, 3> J;
  const std::array<const std::array<double, 20>*, 3> d = {&t.dl, &t.dp, &t.dh};
  const std::array<double, 3> in_scale = {lon_scale, lat_scale, alt_scale};
  auto row_of = [&](const RpcPolynomial& num, const RpcPolynomial& den, double out_scale, int r) {
    const double n = Dot(num, t.t), m = Dot(den, t.t);
    for (int k = 0; k < 3; ++k) {
      const double dn = Dot(num, *d[k]), dm = Dot(den, *d[k]);
      J(r, k) = out_scale * (dn * m - n * dm) / (m * m) / in_scale[k];
    }
  };
  row_of(col_num, col_den, col_scale, 0);
  row_of(row_num, row_den, row_scale, 1);
  return J;
}

Eigen::Vector2d RpcModel::Localize(const Eigen::Vector2d& col_row, double height) const {
  Eigen::Vector2d ll(lon_offset, lat_offset);
  double err = 0;
  for (int it = 0; it < kLocalizeMaxIterations; ++it) {
    const Eigen::Vector3d llh(ll.x(), ll.y(), height);
    const Eigen::Vector2d r = Project(llh) - col_row;
    err = r.norm();
    if (!std::isfinite(err)) break;
    if (err < kLocalizeTolerancePx) return ll;
    const Eigen::Matrix2d J = ProjectJacobian(llh).leftCols<2>();
    if (std::abs(J.determinant()) < 1e-30) break;
    ll -= J.partialPivLu().solve(r);
  }
  Fail("RPC localization of pixel ({:.3f}, {:.3f}) at height {:.2f} m did not converge (residual {:.3g} px)",
       col_row.x(), col_row.y(), height, err);
}

Eigen::Vector3d RpcModel::ViewVectorEnu(const Eigen::Vector3d& llh) const {
  // The satellite lies along the line of sight through the pixel of this point: localize the same pixel at a
  // height kViewProbeHeightM above and take the metric offset in the local tangent plane.
  constexpr double kViewProbeHeightM = 100.0;
  const Eigen::Vector2d px = Project(llh);
  const Eigen::Vector2d up = Localize(px, llh.z() + kViewProbeHeightM);
  const Eigen::Vector2d m = MetresPerDegree(llh.y(), llh.z());
  const Eigen::Vector3d v((up.x() - llh.x()) * m.x(), (up.y() - llh.y()) * m.y(), kViewProbeHeightM);
  return v.normalized();
}

double IntersectionAngleDeg(const Eigen::Vector3d& view_a, const Eigen::Vector3d& view_b) {
  return std::acos(std::clamp(view_a.dot(view_b), -1.0, 1.0)) * 180.0 / M_PI;
}

RpcModel::Incidence RpcModel::IncidenceAt(const Eigen::Vector3d& llh) const {
  const Eigen::Vector3d v = ViewVectorEnu(llh);
  constexpr double kDeg = 180.0 / M_PI;
  double az = std::atan2(v.x(), v.y()) * kDeg;
  if (az < 0) az += 360.0;
  return {std::acos(std::clamp(v.z(), -1.0, 1.0)) * kDeg, az};
}

RpcModel RpcModel::FromGdalMetadata(const std::map<std::string, std::string>& md) {
  RpcModel m;
  m.row_offset = ParseNumber(md, "LINE_OFF");
  m.col_offset = ParseNumber(md, "SAMP_OFF");
  m.lat_offset = ParseNumber(md, "LAT_OFF");
  m.lon_offset = ParseNumber(md, "LONG_OFF");
  m.alt_offset = ParseNumber(md, "HEIGHT_OFF");
  m.row_scale = ParseNumber(md, "LINE_SCALE");
  m.col_scale = ParseNumber(md, "SAMP_SCALE");
  m.lat_scale = ParseNumber(md, "LAT_SCALE");
  m.lon_scale = ParseNumber(md, "LONG_SCALE");
  m.alt_scale = ParseNumber(md, "HEIGHT_SCALE");
  m.row_num = ParseCoeffs(md, "LINE_NUM_COEFF");
  m.row_den = ParseCoeffs(md, "LINE_DEN_COEFF");
  m.col_num = ParseCoeffs(md, "SAMP_NUM_COEFF");
  m.col_den = ParseCoeffs(md, "SAMP_DEN_COEFF");
  for (double s : {m.row_scale, m.col_scale, m.lat_scale, m.lon_scale, m.alt_scale}) {
    if (s == 0) Fail("RPC metadata has a zero scale");
  }
  return m;
}

std::map<std::string, std::string> RpcModel::ToGdalMetadata() const {
  auto num = [](double v) { return fmt::format("{:.17g}", v); };
  return {{"LINE_OFF", num(row_offset)},
          {"SAMP_OFF", num(col_offset)},
          {"LAT_OFF", num(lat_offset)},
          {"LONG_OFF", num(lon_offset)},
          {"HEIGHT_OFF", num(alt_offset)},
          {"LINE_SCALE", num(row_scale)},
          {"SAMP_SCALE", num(col_scale)},
          {"LAT_SCALE", num(lat_scale)},
          {"LONG_SCALE", num(lon_scale)},
          {"HEIGHT_SCALE", num(alt_scale)},
          {"LINE_NUM_COEFF", FormatCoeffs(row_num)},
          {"LINE_DEN_COEFF", FormatCoeffs(row_den)},
          {"SAMP_NUM_COEFF", FormatCoeffs(col_num)},
          {"SAMP_DEN_COEFF", FormatCoeffs(col_den)}};
}

}  // namespace satsplat::geo
