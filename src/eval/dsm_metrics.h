#pragma once
// DSM accuracy against a ground-truth DSM on one grid (docs/eval.md, "DSM evaluation").
//
// MAE_reg is the paper's eq. maereg_fixed: the mean absolute height error after the 3D translation o that
// minimises it, with every error clipped to [-10, 10] m first (paper, section "Evaluation metrics"):
//   MAE_reg = min_o 1/N sum_i min(|pred(x_i + o_x, y_i + o_y) + o_z - gt(x_i, y_i)|, clip).
// Offsets follow one convention everywhere: pred(x + dx, y + dy) + dz ~ gt(x, y), in metres, x east, y north,
// z up. Horizontally: exhaustive integer-pixel search within a radius, then a compass search on bilinear
// resamplings of the prediction down to a fraction of a pixel. Vertically: for each horizontal offset the
// clipped-L1-optimal dz, found by majorise-minimise (median of the differences, then medians of the inliers).
//
// Also the score of Sat-NeRF and EOGS (they call the `dsmr` package), reimplemented: integer horizontal shift
// maximising normalised cross-correlation on a 2x pyramid, dz = mean difference, MAE without clipping.

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

namespace satsplat::eval {

// Errors are clipped to [-clip, clip] before averaging (paper, "Evaluation metrics": "the error values are
// clipped to the range of [-10, 10] meters prior to evaluation").
inline constexpr double kDefaultErrorClipM = 10.0;
// Horizontal search radius. The paper does not give one; 5 m (10 px at the DFC2019 GSD of 0.5 m) covers the
// metre-level geolocation residuals left by RPC bundle adjustment with a safety factor of about 2.
inline constexpr double kDefaultSearchRadiusM = 5.0;
// Completeness threshold: a ground-truth pixel counts as reconstructed when the registered error is below 1 m,
// the threshold of the IARPA CORE3D / Sat-NeRF style "completeness" (fraction of points within 1 m).
inline constexpr double kDefaultCompletenessThresholdM = 1.0;
// Width of the band around buildings scored apart as "near buildings" (non-building pixels within this distance
// of a building pixel): where stereo DSMs smear facades and leave occluded strips, and where shadows fall.
// satsplat's diagnostic, not the paper's: 6 m is the synthetic init DSM's smear length
// (synth::InitDsmOptions::smear_length_m) and about a storey-and-a-half of shadow at 45 deg sun. 0 disables it.
inline constexpr double kDefaultNearBuildingM = 6.0;
// Sub-pixel refinement stops when the compass step is below 1/32 px (1.6 cm at 0.5 m GSD), well under the
// 0.05 m registration accuracy the tests ask for.
inline constexpr double kDefaultSubpixelStepPx = 1.0 / 32.0;
// Majorise-minimise iterations for the clipped-L1 vertical offset; each never increases the objective and it
// stops when the inlier set no longer changes (after a few iterations in practice).
inline constexpr int kMaxVerticalIterations = 30;
// Integer search cost: (2 r + 1)^2 shifts over all pixels (1225 shifts at 0.3 m GSD). On masks of at least
// 65,536 pixels (256^2) the window is first scored on every 4th row and column (1/16 of the pixels, still
// 16k+ samples), and only the best shifts and their neighbours on all pixels: the same optimum
// (tests/eval: DsmMetrics.CoarseSearchFindsTheExhaustiveOptimum), several times faster on large boxes
// (docs/eval.md gives the speed-up).
inline constexpr int kDefaultCoarseStridePx = 4;
inline constexpr std::int64_t kDefaultCoarseMinPixels = 65536;
// dsmr (Sat-NeRF / EOGS): +-5 px NCC search per pyramid level; a level is halved while its short side is over
// 100 px.
inline constexpr int kDsmrSearchRangePx = 5;
inline constexpr int kDsmrMinPyramidSidePx = 100;

struct DsmScoreOptions {
  double error_clip_m = kDefaultErrorClipM;
  double search_radius_m = kDefaultSearchRadiusM;
  double completeness_threshold_m = kDefaultCompletenessThresholdM;
  double subpixel_step_px = kDefaultSubpixelStepPx;
  int coarse_stride_px = kDefaultCoarseStridePx;  // 1: always exhaustive on all pixels
  std::int64_t coarse_min_pixels = kDefaultCoarseMinPixels;
  bool subpixel = true;               // false: integer-pixel registration only
  bool buildings_own_offset = false;  // false: buildings are scored at the scene's offset (docs/eval.md)
  double near_building_m = kDefaultNearBuildingM;  // band of the near_buildings subset; 0: not scored
  // Throws satsplat::Error naming the bad option.
  void Check() const;
};

// The evaluation problem on the ground-truth grid. The prediction is already resampled onto the same grid
// extended by `margin_px` pixels on every side, so horizontal shifts up to the margin read real data.
struct DsmPair {
  int width = 0, height = 0;  // ground-truth grid (the box)
  double pixel_x_m = 0.5;     // pixel size eastward (> 0)
  double pixel_y_m = 0.5;     // pixel size southward (> 0): row r + 1 is pixel_y_m south of row r
  int margin_px = 0;
  std::vector<float> gt;               // width * height, NaN = nodata
  std::vector<float> pred;             // (width + 2 margin) * (height + 2 margin), NaN = no prediction
  std::vector<std::uint8_t> water;     // empty or width * height, 1 = masked out (LAS class 9)
  std::vector<std::uint8_t> building;  // empty or width * height, 1 = LAS class 6

  int pred_width() const { return width + 2 * margin_px; }
  int pred_height() const { return height + 2 * margin_px; }
  // Prediction on the ground-truth pixel (row, col), i.e. without shift.
  float PredAt(int row, int col) const {
    return pred[static_cast<std::size_t>(row + margin_px) * pred_width() + col + margin_px];
  }
  // Throws satsplat::Error when the sizes disagree.
  void Check() const;
};

// A horizontal offset in pixels of the ground-truth grid: the prediction is read at (col + u, row + v).
struct PixelShift {
  double u = 0, v = 0;
};

struct DsmScore {
  double mae_reg_m = 0;               // clipped, registered (eq. maereg_fixed)
  double mae_m = 0;                   // clipped, no registration (o = 0)
  std::array<double, 3> offset_m{};   // dx east, dy north, dz up: pred(x + dx, y + dy) + dz ~ gt(x, y)
  PixelShift offset_px;               // the horizontal part in pixels (u = +col, v = +row = south)
  double rmse_m = 0;                  // clipped, registered
  double median_ae_m = 0;             // clipped, registered
  double completeness = 0;            // fraction of evaluated pixels with |registered error| < threshold
  double bias_m = 0;                  // mean clipped registered signed error (> 0: the prediction is too high)
  std::int64_t evaluated_pixels = 0;  // valid ground truth (not nodata, not water) in the subset
  std::int64_t scored_pixels = 0;     // of those, with a registered prediction
};

struct DsmrScore {
  double mae_m = 0;                  // no clipping, as Sat-NeRF / EOGS report it
  std::array<double, 3> offset_m{};  // same convention as DsmScore::offset_m
  PixelShift offset_px;              // integer
  std::int64_t scored_pixels = 0;
};

struct DsmEvaluation {
  DsmScore scene;
  std::optional<DsmScore> buildings;  // when the pair has a building mask
  // Non-building pixels within options.near_building_m of a building pixel, and the remaining non-building
  // pixels, both at the scene's offset; when the pair has a building mask and the subset is not empty.
  std::optional<DsmScore> near_buildings;
  std::optional<DsmScore> open_ground;
  DsmrScore dsmr;
  // Registered signed error pred(x + o) + dz - gt(x), width * height, unclipped, NaN where not scored.
  std::vector<float> registered_error;
};

// Pixels (width * height, 1 = yes) that are not buildings and lie within `radius_m` of a building pixel
// (Euclidean distance between pixel centres, pixel sizes as given). Empty when `building` is empty.
std::vector<std::uint8_t> NearBuildingMask(const std::vector<std::uint8_t>& building, int width, int height,
                                           double pixel_x_m, double pixel_y_m, double radius_m);

// Smallest prediction margin (px) that the registration of `options` needs on a grid of this pixel size: the
// search radius in pixels, one more for the sub-pixel refinement (within a pixel of the integer optimum), one
// more for the bilinear neighbour.
inline constexpr int kRegistrationExtraMarginPx = 2;
int RequiredMarginPx(const DsmScoreOptions& options, double pixel_x_m, double pixel_y_m);

// The vertical offset minimising mean(min(|d_i + dz|, clip)) for differences d_i = pred - gt, and that mean.
// Majorise-minimise from dz = -median(d); `work` is scratch space. Throws satsplat::Error for empty input.
struct VerticalFit {
  double dz = 0;
  double mean_clipped_abs = 0;
};
VerticalFit FitClippedL1Offset(const std::vector<float>& differences, double clip, std::vector<float>& work);

// The full registration of the pair restricted to `mask` (width * height, 1 = evaluate): integer search,
// optional sub-pixel refinement, vertical fit. Returns the offset and its objective value.
struct Registration {
  PixelShift shift;
  double dz = 0;
  double objective_m = 0;
  std::int64_t pixels = 0;
};
Registration RegisterDsm(const DsmPair& pair, const std::vector<std::uint8_t>& mask,
                         const DsmScoreOptions& options);

// All statistics of the subset `mask` at a given offset.
DsmScore ScoreAtOffset(const DsmPair& pair, const std::vector<std::uint8_t>& mask, const PixelShift& shift,
                       double dz, const DsmScoreOptions& options);

// Sat-NeRF / EOGS score (dsmr): the prediction restricted to the box, water set to NaN in the prediction.
DsmrScore ScoreDsmr(const DsmPair& pair);

// Everything above. Throws satsplat::Error when no ground-truth pixel is valid or no prediction overlaps it.
DsmEvaluation EvaluateDsm(const DsmPair& pair, const DsmScoreOptions& options);

}  // namespace satsplat::eval
