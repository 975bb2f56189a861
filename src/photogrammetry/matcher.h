#pragma once
// Dense matching of a rectified pair (paper, "Photogrammetric initialization"; issue 13): semi-global matching
// (Hirschmueller 2008, "Stereo processing by semiglobal matching and mutual information") through OpenCV's
// cv::StereoSGBM, behind one small interface so that another matcher (a census-cost SGM, MGM) can take its
// place.
//
// Disparities follow rectify.h: the left rectified pixel (col, row) matches (col + d, row) in the right
// rectified image. OpenCV's disparity is the opposite (left col - right col); the matcher converts.

#include <cstdint>
#include <string>
#include <vector>

#include "io/raster.h"
#include "photogrammetry/rectify.h"

namespace satsplat::photogrammetry {

// A disparity map on the rectified left image: d[row * width + col], right col = left col + d; NaN where no
// disparity was accepted (no texture, occluded, inconsistent, outside the right image, NaN input).
struct DisparityMap {
  int width = 0, height = 0;
  std::vector<float> d;

  float at(int row, int col) const { return d[std::size_t(row) * std::size_t(width) + std::size_t(col)]; }
  std::int64_t ValidCount() const;
  double ValidFraction() const;  // ValidCount() / (width * height); 0 for an empty map
};

class DisparityMatcher {
 public:
  virtual ~DisparityMatcher() = default;
  // Matches two rectified images of the same size (single band; several bands are averaged; NaN = no data)
  // over `range` (DisparityRange::min/max, rectify.h convention). Throws satsplat::Error for images of
  // different sizes, an empty or inverted range, or a search that would exceed the matcher's memory budget.
  virtual DisparityMap Match(const io::Image& left, const io::Image& right, const DisparityRange& range) = 0;
  virtual std::string Name() const = 0;
};

// Both images are quantised to 8 bits between these quantiles of their pooled finite values (issue 13: shared
// bounds, so that the same radiance gets the same grey level in both; s2p's 0.5 / 99.5 % stretch of its
// inputs).
inline constexpr double kQuantiseLowQuantile = 0.005;
inline constexpr double kQuantiseHighQuantile = 0.995;
// Matching window (OpenCV: odd, "normally somewhere in the 3..11 range"); 5 px is s2p's and ASP's usual SGM
// kernel scale at 0.3-0.5 m GSD: large enough for the cost, small enough not to round building edges.
inline constexpr int kSgbmBlockSize = 5;
// Smoothness penalties P1 = kP1PerArea * channels * block^2 and P2 = kP2PerArea * channels * block^2: the values
// of OpenCV's documentation and stereo_match sample (8 and 32).
inline constexpr int kSgbmP1PerArea = 8;
inline constexpr int kSgbmP2PerArea = 32;
// Clip of the x-derivative prefilter (OpenCV's sample: 63, the largest it allows).
inline constexpr int kSgbmPreFilterCap = 63;
// Best cost must beat the second best (more than a pixel away) by this percentage (OpenCV: "a value within the
// 5-15 range is good enough"); it rejects flat, textureless cost curves.
inline constexpr int kSgbmUniquenessRatio = 10;
// Speckle removal: connected disparity regions (neighbours within kSpeckleRangePx) smaller than
// kSpeckleWindowPx pixels are invalidated (OpenCV: window "somewhere in the 50-200 range", range "1 or 2").
inline constexpr int kSpeckleWindowPx = 100;
inline constexpr int kSpeckleRangePx = 2;
// Left-right consistency: |dL(x) + dR(x + dL(x))| above this is an occlusion or a mismatch (s2p and ASP: 1 px).
inline constexpr double kLeftRightMaxDiffPx = 1.0;
// Texture: a left pixel whose matching window's standard deviation (8-bit grey levels, after the shared
// quantisation) is below this gets no disparity. SGM's aggregated cost is flat there and OpenCV's uniqueness
// test lets a perfectly flat curve through (a constant pair would get disparities everywhere); one grey level,
// the quantisation step, is a window without signal above rounding (the analogue of StereoBM's
// textureThreshold, which StereoSGBM lacks).
inline constexpr double kMinTextureStd = 1.0;
// Memory budget of one SGM pass. The full 8-path mode keeps the cost volume and its aggregate for the whole
// image (4 bytes per pixel and disparity, over the padded width, PadColumns); 2 GB holds a 1000 x 1000 window
// with about 300 disparities, far more than a tile needs (a 128 m tile with its margin at 0.5 m GSD is about
// 400 x 400 px with a hundred disparities: about 0.1 GB).
inline constexpr double kSgbmMaxMemoryMb = 2048.0;

enum class SgbmMode {
  kAuto,        // full 8-path when it fits the budget, else the single-pass fallback
  kFull8Path,   // cv::StereoSGBM::MODE_HH
  kSinglePass,  // cv::StereoSGBM::MODE_SGBM (5 paths, one pass: rows of the cost volume only)
  kThreeWay,    // cv::StereoSGBM::MODE_SGBM_3WAY (3 paths, multi-threaded, rows only)
};
const char* ModeName(SgbmMode mode);

struct SgbmOptions {
  int block_size = kSgbmBlockSize;
  int p1_per_area = kSgbmP1PerArea;
  int p2_per_area = kSgbmP2PerArea;
  int prefilter_cap = kSgbmPreFilterCap;
  int uniqueness_ratio = kSgbmUniquenessRatio;
  int speckle_window_px = kSpeckleWindowPx;  // 0: no speckle removal
  int speckle_range_px = kSpeckleRangePx;
  double min_texture_std = kMinTextureStd;  // 0: no texture test
  // A second pass on the mirrored pair gives the right image's disparities; OpenCV's cheaper internal test
  // (disp12MaxDiff) runs too. false: neither.
  bool left_right_check = true;
  double left_right_max_diff_px = kLeftRightMaxDiffPx;
  double quantile_low = kQuantiseLowQuantile, quantile_high = kQuantiseHighQuantile;
  SgbmMode mode = SgbmMode::kAuto;
  // Used by kAuto when the full 8-path mode does not fit the budget.
  SgbmMode fallback_mode = SgbmMode::kSinglePass;
  double max_memory_mb = kSgbmMaxMemoryMb;

  void Check() const;
};

// How a search will run: OpenCV's window (its disparities left - right in [min_disparity, min_disparity +
// num_disparities - 1], covering the rectify.h range negated with a pixel to spare on each side for the
// sub-pixel fit, num_disparities a multiple of 16), the mode and its estimated memory.
struct SgbmPlan {
  int min_disparity = 0, num_disparities = 16;
  SgbmMode mode = SgbmMode::kFull8Path;
  double memory_mb = 0;
};
// Columns added on each side of both images before matching (replicated borders), so that OpenCV searches the
// whole window for every column: the window's largest |disparity| plus one.
int PadColumns(const SgbmPlan& plan);
// OpenCV's window for `range` (rectify.h convention).
void OpenCvDisparityWindow(const DisparityRange& range, int* min_disparity, int* num_disparities);
// Estimated bytes of one SGM pass of `mode` (after OpenCV's calcBuffers: cost and aggregate volumes of all rows
// for the full mode, of a few rows for the others).
double SgbmMemoryBytes(SgbmMode mode, int width, int height, int num_disparities, int block_size);
// The plan for a width x height pair (its memory for the padded width); throws satsplat::Error naming the image
// size, the number of disparities and the memory needed and allowed when even the fallback mode exceeds
// options.max_memory_mb.
SgbmPlan PlanSgbm(int width, int height, const DisparityRange& range, const SgbmOptions& options);

// What the last Match() did.
struct SgbmReport {
  SgbmPlan plan;
  std::int64_t matched = 0;      // valid pixels of the left-to-right pass
  std::int64_t textureless = 0;  // of those, rejected by the texture test
  std::int64_t lr_rejected = 0;  // of those, rejected by the left-right check
  std::int64_t valid = 0;        // valid pixels of the result
  double quantise_low = 0, quantise_high = 0;
};

class SgbmMatcher : public DisparityMatcher {
 public:
  explicit SgbmMatcher(const SgbmOptions& options = {});
  DisparityMap Match(const io::Image& left, const io::Image& right, const DisparityRange& range) override;
  std::string Name() const override { return "sgbm"; }
  const SgbmReport& report() const { return report_; }

 private:
  SgbmOptions options_;
  SgbmReport report_;
};

}  // namespace satsplat::photogrammetry
