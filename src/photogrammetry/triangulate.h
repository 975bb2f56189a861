#pragma once
// Triangulation of the matches of a rectified pair (paper, "Photogrammetric initialization"; issue 13): the
// closed form through the pair's two affine cameras (four linear equations in the three coordinates, least
// squares), refined by Gauss-Newton on the RPC reprojection error of both images in 3D, then rejected by
// epipolar error and by the altitude bounds of the box.

#include <Eigen/Core>

#include "geo/affine.h"
#include "photogrammetry/rectify.h"

namespace satsplat::geo {
class TileFrame;
}

namespace satsplat::photogrammetry {

// Largest epipolar error accepted: the norm of the four RPC reprojection residuals (both images, pixels) at the
// triangulated point, i.e. how far the match lies from its epipolar curve. A match on the same rectified row
// inherits at most the rectification residual (0.1 px) and the matcher's sub-pixel error along the row does not
// count; one pixel rejects matches off the epipolar curve while keeping the RPCs' own error (about a tenth of a
// pixel after the bias adjustment) well inside.
inline constexpr double kMaxTriangulationErrorPx = 1.0;
// Gauss-Newton stops when a step moves the point by less than this (a hundredth of a millimetre: far below the
// centimetre the round trip must keep) or after kMaxRefineIterations steps; the affine start is within a few
// centimetres of the RPC solution, so two or three steps suffice.
inline constexpr double kRefineToleranceM = 1e-5;
inline constexpr int kMaxRefineIterations = 10;

struct TriangulationOptions {
  double max_error_px = kMaxTriangulationErrorPx;
  bool refine_with_rpc = true;
  int max_iterations = kMaxRefineIterations;
  double tolerance_m = kRefineToleranceM;
  // Points are kept within [box.min.z - altitude_margin_m, box.max.z + altitude_margin_m].
  double altitude_margin_m = 0.0;

  void Check() const;
};

enum class TriangulationStatus {
  kOk,
  kEpipolarError,    // error_px above max_error_px
  kOutsideAltitude,  // z outside the box's altitude bounds
  kNotConverged,     // the RPC refinement did not settle
};
const char* StatusName(TriangulationStatus s);

struct TriangulatedPoint {
  Eigen::Vector3d p_tile = Eigen::Vector3d::Zero();
  // Norm of the residuals in both images at p_tile, pixels: through the RPCs after the refinement, through the
  // affine cameras without it.
  double error_px = 0;
  int iterations = 0;
  TriangulationStatus status = TriangulationStatus::kOk;
  bool ok() const { return status == TriangulationStatus::kOk; }
};

// Triangulates the matches of one rectified pair. Keeps references to `rect` and `frame`: they must outlive it.
// Not thread-safe, since the frame's PROJ object is not (geo/frame.h): give each thread its own TileFrame and
// Triangulator.
class Triangulator {
 public:
  Triangulator(const Rectification& rect, const geo::TileFrame& frame, const geo::Box3& box,
               const TriangulationOptions& options = {});

  // A match of the rectified images: left pixel (col, row) and disparity d (right pixel (col + d, row)).
  TriangulatedPoint FromRectified(const Eigen::Vector2d& left_rectified, double disparity) const;
  // A match of the original images (RPC pixel convention).
  TriangulatedPoint FromPixels(const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px) const;
  // The closed form alone: least squares of W_l p + b_l = left_px, W_r p + b_r = right_px; `residual_px` (when
  // given) receives the norm of the four residuals.
  Eigen::Vector3d Affine(const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px,
                         double* residual_px = nullptr) const;

 private:
  Eigen::Vector4d RpcResidual(const Eigen::Vector3d& p, const Eigen::Vector2d& left_px,
                              const Eigen::Vector2d& right_px, Eigen::Vector3d* llh) const;

  const Rectification& rect_;
  const geo::TileFrame& frame_;
  geo::Box3 box_;
  TriangulationOptions options_;
  Eigen::Matrix<double, 4, 3> A_;     // [W_l; W_r]
  Eigen::Vector4d b_;                 // [b_l; b_r]
  Eigen::Matrix<double, 3, 4> pinv_;  // (A^T A)^-1 A^T
  Eigen::Matrix3d dllh_dp_;           // d(lon, lat, h) / d(tile frame) at the box centre
};

}  // namespace satsplat::photogrammetry
