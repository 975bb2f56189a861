#include "photogrammetry/rectify.h"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "geo/frame.h"
#include "geo/rpc.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {
namespace {

using Map = Eigen::Matrix<double, 2, 3>;

Eigen::Vector2d Apply(const Map& m, const Eigen::Vector2d& px) { return m.leftCols<2>() * px + m.col(2); }

Eigen::Vector2d ApplyInverse(const Map& m, const Eigen::Vector2d& rect) {
  return m.leftCols<2>().inverse() * (rect - m.col(2));
}

struct VirtualMatch {
  Eigen::Vector3d p;
  Eigen::Vector2d left, right;
};

double Lerp(double a, double b, int i, int n) {
  return n == 1 ? 0.5 * (a + b) : a + (b - a) * double(i) / (n - 1);
}

std::vector<VirtualMatch> VirtualMatches(const StereoView& l, const StereoView& r, const geo::TileFrame& frame,
                                         const geo::Box3& box, int nxy, int nz) {
  std::vector<VirtualMatch> out;
  out.reserve(std::size_t(nxy) * nxy * nz);
  for (int k = 0; k < nz; ++k) {
    for (int j = 0; j < nxy; ++j) {
      for (int i = 0; i < nxy; ++i) {
        const Eigen::Vector3d p(Lerp(box.min.x(), box.max.x(), i, nxy), Lerp(box.min.y(), box.max.y(), j, nxy),
                                Lerp(box.min.z(), box.max.z(), k, nz));
        const Eigen::Vector3d llh = frame.LonLatHFromTile(p);
        out.push_back({p, l.rpc.Project(llh), r.rpc.Project(llh)});
      }
    }
  }
  return out;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

void RectificationOptions::Check() const {
  SATSPLAT_CHECK_OPTION_GE(samples_xy, 2);
  SATSPLAT_CHECK_OPTION_GE(samples_z, 2);
  SATSPLAT_CHECK_OPTION(std::isfinite(max_residual_px) && max_residual_px > 0, max_residual_px,
                        "must be finite and > 0");
  SATSPLAT_CHECK_OPTION_FINITE_GE(disparity_margin_px, 0.0);
  SATSPLAT_CHECK_OPTION(std::isfinite(tie_max_row_error_px) && tie_max_row_error_px > 0, tie_max_row_error_px,
                        "must be finite and > 0");
}

StereoView ViewOf(const io::SatImage& image) { return {image.name, image.rpc, image.width, image.height}; }

Eigen::Vector2d Rectification::LeftToRectified(const Eigen::Vector2d& px) const { return Apply(left_map, px); }
Eigen::Vector2d Rectification::RightToRectified(const Eigen::Vector2d& px) const { return Apply(right_map, px); }
Eigen::Vector2d Rectification::LeftFromRectified(const Eigen::Vector2d& rect) const {
  return ApplyInverse(left_map, rect);
}
Eigen::Vector2d Rectification::RightFromRectified(const Eigen::Vector2d& rect) const {
  return ApplyInverse(right_map, rect);
}

Rectification RectifyPair(const StereoView& left, const StereoView& right, const geo::TileFrame& frame,
                          const geo::Box3& box, const std::vector<PixelMatch>& tie_points,
                          const RectificationOptions& options) {
  options.Check();
  SATSPLAT_CHECK((box.max - box.min).minCoeff() > 0,
                 "the box must have a positive extent on every axis, got {} x {} x {}", box.max.x() - box.min.x(),
                 box.max.y() - box.min.y(), box.max.z() - box.min.z());
  Rectification r;
  r.left = left;
  r.right = right;
  geo::AffineFitOptions fit_options;
  fit_options.samples_xy = options.samples_xy;
  fit_options.samples_z = options.samples_z;
  r.left_camera = geo::FitAffineCamera(left.rpc, frame, box, left.width, left.height, fit_options).camera;
  r.right_camera = geo::FitAffineCamera(right.rpc, frame, box, right.width, right.height, fit_options).camera;

  // Affine fundamental matrix: the normal n = (a, b, c, d) of the hyperplane a x_l + b y_l + c x_r + d y_r + e = 0
  // through the virtual matches, by SVD of the centred 4-vectors (H&Z algorithm 14.1).
  const std::vector<VirtualMatch> vm =
      VirtualMatches(left, right, frame, box, options.samples_xy, options.samples_z);
  Eigen::Vector4d mean = Eigen::Vector4d::Zero();
  for (const auto& m : vm) mean += Eigen::Vector4d(m.left.x(), m.left.y(), m.right.x(), m.right.y());
  mean /= double(vm.size());
  Eigen::MatrixXd centred(vm.size(), 4);
  for (std::size_t k = 0; k < vm.size(); ++k) {
    centred.row(Eigen::Index(k)) =
        (Eigen::Vector4d(vm[k].left.x(), vm[k].left.y(), vm[k].right.x(), vm[k].right.y()) - mean).transpose();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(centred, Eigen::ComputeFullV);
  const Eigen::Vector4d sv = svd.singularValues();
  // The two views must not be parallel: the matches span 3 dimensions of the 4 (the epipolar constraint removes
  // one); parallel views leave only the 2 of the ground plane, the third then no larger than the fourth.
  constexpr double kMinThirdToFourthSingularValue = 10.0;
  if (!(sv(2) > kMinThirdToFourthSingularValue * sv(3))) {
    Fail(
        "{} and {}: the views are (nearly) parallel over the box, no epipolar geometry (singular values {:.3g}, "
        "{:.3g})",
        left.name, right.name, sv(2), sv(3));
  }
  Eigen::Vector4d n = svd.matrixV().col(3);
  if (n(1) < 0) n = -n;  // rows keep their direction: the left map's row axis has a positive y component
  const double e = -n.dot(mean);
  r.fundamental << 0, 0, n(2), 0, 0, n(3), n(0), n(1), e;
  const double nl = n.head<2>().norm(), nr = n.tail<2>().norm();
  if (!(nl > 0 && nr > 0)) Fail("{} and {}: degenerate epipolar geometry", left.name, right.name);

  // Rows: row_l = s (a x_l + b y_l) and row_r = -s (c x_r + d y_r + e) agree on every match; the common scale s
  // is the geometric mean so that neither image is favoured. The left columns complete a similarity.
  const double s = 1.0 / std::sqrt(nl * nr);
  Map L;
  L << s * n(1), -s * n(0), 0, s * n(0), s * n(1), 0;
  Map R = Map::Zero();
  R.row(1) << -s * n(2), -s * n(3), -s * e;
  // Right columns: fitted to the left columns at the middle altitude (disparity 0 there).
  {
    const int nxy = options.samples_xy;
    geo::Box3 mid = box;
    mid.min.z() = mid.max.z() = 0.5 * (box.min.z() + box.max.z());
    std::vector<VirtualMatch> plane;
    plane.reserve(std::size_t(nxy) * nxy);
    for (int j = 0; j < nxy; ++j) {
      for (int i = 0; i < nxy; ++i) {
        const Eigen::Vector3d p(Lerp(box.min.x(), box.max.x(), i, nxy), Lerp(box.min.y(), box.max.y(), j, nxy),
                                mid.min.z());
        const Eigen::Vector3d llh = frame.LonLatHFromTile(p);
        plane.push_back({p, left.rpc.Project(llh), right.rpc.Project(llh)});
      }
    }
    Eigen::MatrixXd A(plane.size(), 3);
    Eigen::VectorXd y(plane.size());
    for (std::size_t k = 0; k < plane.size(); ++k) {
      A.row(Eigen::Index(k)) << plane[k].right.x(), plane[k].right.y(), 1.0;
      y(Eigen::Index(k)) = Apply(L, plane[k].left).x();
    }
    R.row(0) = A.colPivHouseholderQr().solve(y).transpose();
  }
  if (!(std::abs(R.leftCols<2>().determinant()) > 1e-6)) {
    Fail("{} and {}: the right rectifying map is singular", left.name, right.name);
  }

  // The geometry's own residual.
  double sum2 = 0;
  for (const auto& m : vm) {
    const double d = Apply(L, m.left).y() - Apply(R, m.right).y();
    r.residual_max_px = std::max(r.residual_max_px, std::abs(d));
    sum2 += d * d;
  }
  r.residual_rms_px = std::sqrt(sum2 / double(vm.size()));
  if (r.residual_max_px > options.max_residual_px) {
    const std::string what = fmt::format(
        "{} and {}: epipolar residual of the affine rectification {:.3f} px over the box ({:.0f} x {:.0f} m, "
        "heights {:.1f} to {:.1f}) exceeds {} px",
        left.name, right.name, r.residual_max_px, box.max.x() - box.min.x(), box.max.y() - box.min.y(),
        box.min.z(), box.max.z(), options.max_residual_px);
    if (options.residual_policy == ResidualPolicy::kFail) Fail("{}: rectify a smaller box", what);
    r.needs_subdivision = true;
    r.warnings.push_back(what + ": subdivide the box");
  }

  // Registration from the tie points.
  std::vector<PixelMatch> ties;
  if (!tie_points.empty()) {
    std::vector<double> drow;
    drow.reserve(tie_points.size());
    for (const auto& t : tie_points) drow.push_back(Apply(L, t.left).y() - Apply(R, t.right).y());
    const double med = Median(drow);
    if (options.register_rows) {
      r.row_offset_px = med;
      R(1, 2) += med;
    }
    std::vector<double> dcol;
    for (std::size_t k = 0; k < tie_points.size(); ++k) {
      // Rows apart after the registration (the raw difference without it).
      if (std::abs(drow[k] - r.row_offset_px) > options.tie_max_row_error_px) {
        ++r.tie_points_rejected;
        continue;
      }
      ties.push_back(tie_points[k]);
      dcol.push_back(Apply(R, tie_points[k].right).x() - Apply(L, tie_points[k].left).x());
    }
    if (options.register_columns && !dcol.empty()) {
      r.column_offset_px = -Median(dcol);
      R(0, 2) += r.column_offset_px;
    }
    r.tie_points_used = int(ties.size());
    if (r.tie_points_rejected > 0) {
      r.warnings.push_back(
          fmt::format("{} of {} tie points are more than {} px off their epipolar line and were "
                      "ignored",
                      r.tie_points_rejected, tie_points.size(), options.tie_max_row_error_px));
    }
    if (std::abs(r.row_offset_px) > options.tie_max_row_error_px) {
      r.warnings.push_back(
          fmt::format("the tie points sit {:.2f} px apart across the epipolar lines: the RPCs of "
                      "{} and {} are biased (run the bias adjustment first)",
                      r.row_offset_px, left.name, right.name));
    }
  }

  // The rectified window: the box's projections in both images, shifted to start at (0, 0).
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(INFINITY), hi = Eigen::Vector2d::Constant(-INFINITY);
  for (const auto& m : vm) {
    for (const Eigen::Vector2d& q : {Apply(L, m.left), Apply(R, m.right)}) {
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
  }
  const Eigen::Vector2d origin = lo.array().floor();
  L.col(2) -= origin;
  R.col(2) -= origin;
  r.width = int(std::ceil(hi.x() - origin.x())) + 1;
  r.height = int(std::ceil(hi.y() - origin.y())) + 1;
  r.left_map = L;
  r.right_map = R;

  // Disparity range: the altitude bounds', narrowed to the tie points' (plus the margin), never clipping them.
  DisparityRange& dr = r.disparity;
  dr.altitude_min = INFINITY;
  dr.altitude_max = -INFINITY;
  for (const auto& m : vm) {
    const double d = Apply(R, m.right).x() - Apply(L, m.left).x();
    dr.altitude_min = std::min(dr.altitude_min, d);
    dr.altitude_max = std::max(dr.altitude_max, d);
  }
  dr.min = dr.altitude_min;
  dr.max = dr.altitude_max;
  if (!ties.empty()) {
    dr.tie_min = INFINITY;
    dr.tie_max = -INFINITY;
    for (const auto& t : ties) {
      const double d = Apply(R, t.right).x() - Apply(L, t.left).x();
      dr.tie_min = std::min(*dr.tie_min, d);
      dr.tie_max = std::max(*dr.tie_max, d);
    }
    dr.min = std::max(*dr.tie_min - options.disparity_margin_px, dr.altitude_min);
    dr.max = std::min(*dr.tie_max + options.disparity_margin_px, dr.altitude_max);
    if (*dr.tie_min < dr.altitude_min) {
      dr.min = *dr.tie_min - options.disparity_margin_px;
      dr.widened = true;
      r.warnings.push_back(
          fmt::format("tie points reach disparity {:.2f} px, below the {:.2f} px of the lowest "
                      "altitude {:.1f} m: range widened to keep them (are the altitude bounds too "
                      "tight, or the RPCs biased?)",
                      *dr.tie_min, dr.altitude_min, box.min.z() + frame.origin().z()));
    }
    if (*dr.tie_max > dr.altitude_max) {
      dr.max = *dr.tie_max + options.disparity_margin_px;
      dr.widened = true;
      r.warnings.push_back(
          fmt::format("tie points reach disparity {:.2f} px, above the {:.2f} px of the highest "
                      "altitude {:.1f} m: range widened to keep them (are the altitude bounds too "
                      "tight, or the RPCs biased?)",
                      *dr.tie_max, dr.altitude_max, box.max.z() + frame.origin().z()));
    }
  }
  return r;
}

namespace {

void Subdivide(const StereoView& left, const StereoView& right, const geo::TileFrame& frame, const geo::Box3& box,
               const std::vector<PixelMatch>& tie_points, const RectificationOptions& options, int depth_left,
               std::vector<RectifiedPiece>& out) {
  // The tie points of this piece: left pixels inside the bounding box of the piece's corners in the left image.
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(INFINITY), hi = Eigen::Vector2d::Constant(-INFINITY);
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d corner((k & 1) ? box.max.x() : box.min.x(), (k & 2) ? box.max.y() : box.min.y(),
                                 (k & 4) ? box.max.z() : box.min.z());
    const Eigen::Vector2d px = left.rpc.Project(frame.LonLatHFromTile(corner));
    lo = lo.cwiseMin(px);
    hi = hi.cwiseMax(px);
  }
  std::vector<PixelMatch> ties;
  for (const auto& t : tie_points) {
    if ((t.left.array() >= lo.array()).all() && (t.left.array() <= hi.array()).all()) ties.push_back(t);
  }
  RectificationOptions o = options;
  o.residual_policy = depth_left > 0 ? ResidualPolicy::kReport : ResidualPolicy::kFail;
  Rectification r = RectifyPair(left, right, frame, box, ties, o);
  if (!r.needs_subdivision) {
    out.push_back({box, std::move(r)});
    return;
  }
  const Eigen::Vector3d mid = 0.5 * (box.min + box.max);
  for (int q = 0; q < 4; ++q) {
    geo::Box3 b = box;
    (q & 1 ? b.min : b.max).x() = mid.x();
    (q & 2 ? b.min : b.max).y() = mid.y();
    Subdivide(left, right, frame, b, tie_points, options, depth_left - 1, out);
  }
}

}  // namespace

std::vector<RectifiedPiece> RectifySubdivided(const StereoView& left, const StereoView& right,
                                              const geo::TileFrame& frame, const geo::Box3& box,
                                              const std::vector<PixelMatch>& tie_points,
                                              const RectificationOptions& options, int max_depth) {
  SATSPLAT_CHECK(max_depth >= 0, "max_depth must be >= 0, got {}", max_depth);
  std::vector<RectifiedPiece> out;
  Subdivide(left, right, frame, box, tie_points, options, max_depth, out);
  return out;
}

double DisparityOf(const Rectification& r, const geo::TileFrame& frame, const Eigen::Vector3d& p_tile) {
  const Eigen::Vector3d llh = frame.LonLatHFromTile(p_tile);
  return r.RightToRectified(r.right.rpc.Project(llh)).x() - r.LeftToRectified(r.left.rpc.Project(llh)).x();
}

PixelWindow SourceWindow(const Map& map, int out_width, int out_height, int image_width, int image_height) {
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(INFINITY), hi = Eigen::Vector2d::Constant(-INFINITY);
  for (double c : {-0.5, out_width - 0.5}) {
    for (double rr : {-0.5, out_height - 0.5}) {
      const Eigen::Vector2d q = ApplyInverse(map, {c, rr});
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
  }
  // One pixel to spare on each side for the bilinear interpolation.
  const int c0 = std::max(0, int(std::floor(lo.x())) - 1), r0 = std::max(0, int(std::floor(lo.y())) - 1);
  const int c1 = std::min(image_width - 1, int(std::ceil(hi.x())) + 1);
  const int r1 = std::min(image_height - 1, int(std::ceil(hi.y())) + 1);
  if (c1 < c0 || r1 < r0) return {};
  return {c0, r0, c1 - c0 + 1, r1 - r0 + 1};
}

io::Image ResampleRectified(const io::Image& window, const PixelWindow& where, const Map& map, int out_width,
                            int out_height) {
  SATSPLAT_CHECK(window.width == where.width && window.height == where.height,
                 "the window is {} x {} pixels but `where` says {} x {}", window.width, window.height, where.width,
                 where.height);
  SATSPLAT_CHECK(out_width > 0 && out_height > 0, "empty output {} x {}", out_width, out_height);
  io::Image out(out_width, out_height, window.bands, std::numeric_limits<float>::quiet_NaN());
  if (where.empty()) return out;
  const Eigen::Matrix2d inv = map.leftCols<2>().inverse();
  const Eigen::Vector2d t = map.col(2);
  const int w = window.width, h = window.height;
  for (int row = 0; row < out_height; ++row) {
    for (int col = 0; col < out_width; ++col) {
      const Eigen::Vector2d src = inv * (Eigen::Vector2d(col, row) - t);
      const double x = src.x() - where.col0, y = src.y() - where.row0;
      if (!(x >= 0 && y >= 0 && x <= w - 1 && y <= h - 1)) continue;
      const int x0 = std::min(int(x), std::max(0, w - 2)), y0 = std::min(int(y), std::max(0, h - 2));
      const int x1 = std::min(x0 + 1, w - 1), y1 = std::min(y0 + 1, h - 1);
      const double fx = x - x0, fy = y - y0;
      for (int b = 0; b < window.bands; ++b) {
        const double v = (1 - fy) * ((1 - fx) * window.at(b, y0, x0) + fx * window.at(b, y0, x1)) +
                         fy * ((1 - fx) * window.at(b, y1, x0) + fx * window.at(b, y1, x1));
        out.at(b, row, col) = float(v);
      }
    }
  }
  return out;
}

}  // namespace satsplat::photogrammetry
