#pragma once
// Affine epipolar rectification of a stereo pair over a tile box, and the pair's disparity range (paper,
// "Photogrammetric initialization"; issue 13). Over a tile (a few hundred metres) a pushbroom camera is affine to
// a small fraction of a pixel, so one affine map per image makes the epipolar lines horizontal and aligned
// (de Franchis, Meinhardt-Llopis, Michel, Morel, Facciolo 2014, "An automatic and modular stereo pipeline for
// pushbroom images", section 3).
//
// The maps are computed from virtual matches: a grid of tile-frame points at several altitudes projected through
// both RPCs. Their affine fundamental matrix (Hartley & Zisserman, "Multiple View Geometry", 2nd ed., algorithm
// 14.1: the normal of the 4D hyperplane through the centred matches) gives the epipolar direction in each image.
// The left map is a similarity (rotation + scale), the right one a rotation + scale for the rows, with the
// same row scale so that rows agree, and a shear + scale + translation for the columns fitted so that points of
// the box's middle altitude have disparity 0: disparity then measures height above that plane.
//
// Pixels are in the RPC convention (geo/rpc.h); a rectified pixel (col, row) of the left image corresponds to
// (col + disparity, row) in the rectified right image.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "geo/affine.h"
#include "io/dataset.h"
#include "io/raster.h"
#include "photogrammetry/pixel_window.h"
#include "splat/camera.h"

namespace satsplat::geo {
class TileFrame;
}

namespace satsplat::photogrammetry {

// Largest epipolar residual (rows apart after rectification, over the virtual matches) accepted: a tenth of a
// pixel (issue 13; s2p subdivides its tiles for the same reason) keeps the matcher's one-dimensional search on
// the true epipolar curve.
inline constexpr double kMaxRectificationResidualPx = 0.1;
// Additive margin around the tie points' disparities: the sparse tie points miss the highest roofs and deepest
// streets; at 0.5 m GSD and a 15-20 deg intersection angle one metre of height is about 0.6 px of disparity, so
// 5 px covers about 8 m of unsampled relief plus the tie points' sub-pixel error.
inline constexpr double kDisparityMarginPx = 5.0;
// Tie points whose rectified rows differ by more than this (after the row registration) are not on the same
// epipolar line and take no part in the registration's result or the disparity range: an inlier of the affine
// fundamental RANSAC is within a sub-pixel threshold, so 1 px only rejects outliers.
inline constexpr double kTiePointMaxRowErrorPx = 1.0;

// One image of the pair: its RPC (bias-corrected when an adjustment was run) and size.
struct StereoView {
  std::string name;
  geo::RpcModel rpc;
  int width = 0, height = 0;
};
StereoView ViewOf(const io::SatImage& image);

// A match between the two (unrectified) images, pixels in the RPC convention.
struct PixelMatch {
  Eigen::Vector2d left = Eigen::Vector2d::Zero();
  Eigen::Vector2d right = Eigen::Vector2d::Zero();
};

enum class ResidualPolicy {
  kFail,    // throw satsplat::Error when the residual exceeds max_residual_px
  kReport,  // set Rectification::needs_subdivision and let the caller rectify smaller boxes
};

struct RectificationOptions {
  // Virtual matches: samples_xy x samples_xy x samples_z grid points over the box (the affine fit's grid,
  // geo::AffineFitOptions, which resolves an RPC's curvature over a tile).
  int samples_xy = 11;
  int samples_z = 5;
  double max_residual_px = kMaxRectificationResidualPx;
  ResidualPolicy residual_policy = ResidualPolicy::kFail;
  // Vertical registration from the tie points: the right image's rows are shifted by the median row difference,
  // which absorbs a residual RPC bias across the epipolar lines.
  bool register_rows = true;
  // Horizontal registration: the right image's columns are shifted by the tie points' median disparity. Off by
  // default: the virtual matches already put the box's middle altitude at disparity 0, and the shift would
  // only move the disparity range, which the tie points give anyway.
  bool register_columns = false;
  double disparity_margin_px = kDisparityMarginPx;
  double tie_max_row_error_px = kTiePointMaxRowErrorPx;

  void Check() const;
};

// Disparity search range of a rectified pair: right col = left col + d, d in [min, max].
struct DisparityRange {
  double min = 0, max = 0;
  // What the box's altitude bounds allow: the disparities of the virtual matches between box.min.z and
  // box.max.z.
  double altitude_min = 0, altitude_max = 0;
  // The used tie points' extreme disparities, before the margin; absent without tie points.
  std::optional<double> tie_min, tie_max;
  // True when tie points fell outside the altitude range and the range was widened to keep them.
  bool widened = false;
};

struct Rectification {
  StereoView left, right;
  // Affine cameras of both images over the box (geo::FitAffineCamera), for triangulation.
  splat::AffineCamera left_camera, right_camera;
  // Affine fundamental matrix: [x_r, y_r, 1] F [x_l, y_l, 1]^T = 0 on matches (H&Z eq. 14.1 form).
  Eigen::Matrix3d fundamental = Eigen::Matrix3d::Zero();
  // Rectified pixel = map * (col, row, 1) for each image.
  Eigen::Matrix<double, 2, 3> left_map = Eigen::Matrix<double, 2, 3>::Zero();
  Eigen::Matrix<double, 2, 3> right_map = Eigen::Matrix<double, 2, 3>::Zero();
  // Size of both rectified images: the box's projections fit in [0, width - 1] x [0, height - 1].
  int width = 0, height = 0;
  // |rectified row left - rectified row right| over the virtual matches through the RPCs, before any
  // registration (the geometry's own residual).
  double residual_max_px = 0, residual_rms_px = 0;
  bool needs_subdivision = false;
  // Registration applied to the right map (rows and columns added), from the tie points.
  double row_offset_px = 0, column_offset_px = 0;
  int tie_points_used = 0, tie_points_rejected = 0;
  DisparityRange disparity;
  std::vector<std::string> warnings;

  Eigen::Vector2d LeftToRectified(const Eigen::Vector2d& px) const;
  Eigen::Vector2d RightToRectified(const Eigen::Vector2d& px) const;
  Eigen::Vector2d LeftFromRectified(const Eigen::Vector2d& rect) const;
  Eigen::Vector2d RightFromRectified(const Eigen::Vector2d& rect) const;
};

// Rectifies `left` and `right` over `box` (tile frame `frame`). `tie_points` (optional) register the pair and
// give its disparity range; without them the range is the altitude bounds'. Throws satsplat::Error for a
// degenerate geometry (parallel views) and, under ResidualPolicy::kFail, when residual_max_px exceeds
// options.max_residual_px (the message names both and suggests a smaller box).
Rectification RectifyPair(const StereoView& left, const StereoView& right, const geo::TileFrame& frame,
                          const geo::Box3& box, const std::vector<PixelMatch>& tie_points = {},
                          const RectificationOptions& options = {});

// Quadrant splits RectifySubdivided may make. The residual grows with the square of the box's size (on the JAX
// fixture with a 20 deg partner: 0.05 px at 270 m, 0.18 px at 560 m, 0.69 px at 1.1 km), so 3 halvings bring a
// box of a kilometre or two, far more than a tile, below 0.1 px.
inline constexpr int kMaxSubdivisionDepth = 3;

struct RectifiedPiece {
  geo::Box3 box;  // the piece of the box (all heights)
  Rectification rect;
};

// Rectifies over `box`, splitting it into quadrants (halves in x and y) wherever the residual exceeds
// options.max_residual_px, at most max_depth times. Each piece gets the tie points whose left pixel falls in the
// piece's projection into the left image. The pieces tile the box. Throws satsplat::Error when a piece still
// exceeds the limit after max_depth splits.
std::vector<RectifiedPiece> RectifySubdivided(const StereoView& left, const StereoView& right,
                                              const geo::TileFrame& frame, const geo::Box3& box,
                                              const std::vector<PixelMatch>& tie_points = {},
                                              const RectificationOptions& options = {},
                                              int max_depth = kMaxSubdivisionDepth);

// Disparity (right col - left col, rectified) of a tile-frame point seen through both RPCs.
double DisparityOf(const Rectification& r, const geo::TileFrame& frame, const Eigen::Vector3d& p_tile);

// The window of an image (image_width x image_height) that the rectified image of `map` (out_width x
// out_height) samples, with one pixel to spare for the interpolation, clipped to the image (empty when
// disjoint). Read it with io::RasterFile::ReadWindow and resample it with ResampleRectified.
PixelWindow SourceWindow(const Eigen::Matrix<double, 2, 3>& map, int out_width, int out_height, int image_width,
                         int image_height);

// The rectified image of `map`: each output pixel takes the bilinear interpolation of `window` (every band; the
// pixels of `where` in the source image) at map^-1 (col, row); NaN where that falls outside the window.
io::Image ResampleRectified(const io::Image& window, const PixelWindow& where,
                            const Eigen::Matrix<double, 2, 3>& map, int out_width, int out_height);

}  // namespace satsplat::photogrammetry
