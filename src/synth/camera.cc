#include "synth/camera.h"

#include <Eigen/Geometry>
#include <Eigen/QR>
#include <cmath>
#include <vector>

#include "util/error.h"

namespace satsplat::synth {

Eigen::Vector2d SatelliteCamera::Project(const Eigen::Vector3d& p) const {
  const Eigen::Vector3d c = R * (p - centre);
  return principal + focal_px * Eigen::Vector2d(c.x() / c.z(), c.y() / c.z());
}

Eigen::Vector3d SatelliteCamera::RayDirection(const Eigen::Vector2d& px) const {
  const Eigen::Vector2d n = (px - principal) / focal_px;
  return (R.transpose() * Eigen::Vector3d(n.x(), n.y(), 1.0)).normalized();
}

SatelliteCamera MakeSatelliteCamera(const Eigen::Vector3d& target, double off_nadir_deg, double view_azimuth_deg,
                                    double yaw_deg, double gsd_m, const Eigen::Vector3d& lo,
                                    const Eigen::Vector3d& hi, int border_px) {
  const double zen = off_nadir_deg * M_PI / 180, az = view_azimuth_deg * M_PI / 180;
  const Eigen::Vector3d to_sat(std::sin(az) * std::sin(zen), std::cos(az) * std::sin(zen), std::cos(zen));
  const double range = kOrbitAltitudeM / std::cos(zen);
  SatelliteCamera cam;
  cam.centre = target + range * to_sat;
  const Eigen::Vector3d fwd = -to_sat;
  Eigen::Vector3d x = Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(fwd) * fwd;
  x.normalize();
  x = Eigen::AngleAxisd(yaw_deg * M_PI / 180, fwd) * x;
  const Eigen::Vector3d y = fwd.cross(x);  // right-handed: x right, y down, z forward
  cam.R.row(0) = x.transpose();
  cam.R.row(1) = y.transpose();
  cam.R.row(2) = fwd.transpose();
  cam.focal_px = range / gsd_m;
  // Size the image to the box's projection.
  Eigen::Vector2d pmin = Eigen::Vector2d::Constant(1e30), pmax = Eigen::Vector2d::Constant(-1e30);
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d corner((k & 1) ? hi.x() : lo.x(), (k & 2) ? hi.y() : lo.y(), (k & 4) ? hi.z() : lo.z());
    const Eigen::Vector2d p = cam.Project(corner);
    pmin = pmin.cwiseMin(p);
    pmax = pmax.cwiseMax(p);
  }
  cam.width = int(std::ceil(pmax.x() - pmin.x())) + 2 * border_px;
  cam.height = int(std::ceil(pmax.y() - pmin.y())) + 2 * border_px;
  cam.principal = Eigen::Vector2d(border_px, border_px) - pmin;
  return cam;
}

namespace {

std::array<double, 20> Terms(double l, double p, double h) {
  return {1,         l,         p,         h,         l * p,     l * h,     p * h,
          l * l,     p * p,     h * h,     p * l * h, l * l * l, l * p * p, l * h * h,
          l * l * p, p * p * p, p * h * h, l * l * h, p * p * h, h * h * h};
}

}  // namespace

RpcFit FitRpc(const SatelliteCamera& cam, const geo::TileFrame& frame, double h_lo, double h_hi) {
  SATSPLAT_CHECK(h_hi > h_lo, "RPC fit needs a height range, got [{}, {}]", h_lo, h_hi);
  // Footprint: the image corners on the lowest and highest planes.
  double lon_lo = 1e30, lon_hi = -1e30, lat_lo = 1e30, lat_hi = -1e30;
  const double h0 = frame.origin().z();
  for (double h : {h_lo, h_hi}) {
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d px((k & 1) ? cam.width - 0.5 : -0.5, (k & 2) ? cam.height - 0.5 : -0.5);
      const Eigen::Vector3d d = cam.RayDirection(px);
      const double t = (h - h0 - cam.centre.z()) / d.z();
      const Eigen::Vector3d llh = frame.LonLatHFromTile(cam.centre + t * d);
      lon_lo = std::min(lon_lo, llh.x()), lon_hi = std::max(lon_hi, llh.x());
      lat_lo = std::min(lat_lo, llh.y()), lat_hi = std::max(lat_hi, llh.y());
    }
  }
  geo::RpcModel m;
  m.lon_offset = 0.5 * (lon_lo + lon_hi), m.lon_scale = 0.5 * (lon_hi - lon_lo);
  m.lat_offset = 0.5 * (lat_lo + lat_hi), m.lat_scale = 0.5 * (lat_hi - lat_lo);
  m.alt_offset = 0.5 * (h_lo + h_hi), m.alt_scale = 0.5 * (h_hi - h_lo);
  m.col_offset = 0.5 * (cam.width - 1), m.col_scale = 0.5 * cam.width;
  m.row_offset = 0.5 * (cam.height - 1), m.row_scale = 0.5 * cam.height;
  auto sample = [&](double l, double p, double h) {
    const Eigen::Vector3d llh(m.lon_offset + l * m.lon_scale, m.lat_offset + p * m.lat_scale,
                              m.alt_offset + h * m.alt_scale);
    return cam.Project(frame.TileFromLonLatH(llh));
  };
  constexpr int kGridXy = 11, kGridZ = 7;  // fitting samples per axis over [-1, 1]
  std::vector<std::array<double, 3>> pts;
  for (int k = 0; k < kGridZ; ++k)
    for (int j = 0; j < kGridXy; ++j)
      for (int i = 0; i < kGridXy; ++i)
        pts.push_back({-1 + 2.0 * i / (kGridXy - 1), -1 + 2.0 * j / (kGridXy - 1), -1 + 2.0 * k / (kGridZ - 1)});
  Eigen::MatrixXd A(pts.size(), 20);
  Eigen::MatrixXd B(pts.size(), 2);
  for (std::size_t r = 0; r < pts.size(); ++r) {
    const auto t = Terms(pts[r][0], pts[r][1], pts[r][2]);
    for (int c = 0; c < 20; ++c) A(Eigen::Index(r), c) = t[c];
    const Eigen::Vector2d px = sample(pts[r][0], pts[r][1], pts[r][2]);
    B(Eigen::Index(r), 0) = (px.x() - m.col_offset) / m.col_scale;
    B(Eigen::Index(r), 1) = (px.y() - m.row_offset) / m.row_scale;
  }
  const Eigen::MatrixXd X = A.colPivHouseholderQr().solve(B);
  for (int c = 0; c < 20; ++c) {
    m.col_num[c] = X(c, 0);
    m.row_num[c] = X(c, 1);
    m.col_den[c] = m.row_den[c] = (c == 0 ? 1.0 : 0.0);
  }
  // Check between the fitting samples.
  RpcFit fit;
  fit.rpc = m;
  double sum2 = 0;
  int count = 0;
  constexpr int kCheck = 8;
  for (int k = 0; k < kCheck; ++k)
    for (int j = 0; j < kCheck; ++j)
      for (int i = 0; i < kCheck; ++i) {
        const double l = -1 + 2.0 * (i + 0.5) / kCheck, p = -1 + 2.0 * (j + 0.5) / kCheck,
                     h = -1 + 2.0 * (k + 0.5) / kCheck;
        const Eigen::Vector3d llh(m.lon_offset + l * m.lon_scale, m.lat_offset + p * m.lat_scale,
                                  m.alt_offset + h * m.alt_scale);
        const double e = (m.Project(llh) - cam.Project(frame.TileFromLonLatH(llh))).norm();
        sum2 += e * e;
        fit.max_px = std::max(fit.max_px, e);
        ++count;
      }
  fit.rms_px = std::sqrt(sum2 / count);
  return fit;
}

}  // namespace satsplat::synth
