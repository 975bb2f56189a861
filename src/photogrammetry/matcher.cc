#include "photogrammetry/matcher.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {
namespace {

constexpr double kMb = 1024.0 * 1024.0;
// OpenCV's fixed-point disparity scale (StereoMatcher::DISP_SCALE).
constexpr int kDispScale = 16;
// Rows of the cost volume that the row-wise modes keep (after OpenCV's calcBuffers: the block's running sums,
// the current row's cost and aggregate, and the path buffers of two rows for up to 8 directions), rounded up.
constexpr int kRowBuffersBeyondBlock = 40;
// OpenCV's disparities are 16-bit with 4 fraction bits (+-2048 px); a margin for the window's rounding and its
// invalid value.
constexpr double kMaxAbsDisparityPx = 2000.0;
// disp12MaxDiff beyond any disparity: disables OpenCV's internal left-right test.
constexpr int kNoDisp12Check = 1 << 20;

int CvMode(SgbmMode m) {
  switch (m) {
    case SgbmMode::kFull8Path:
      return cv::StereoSGBM::MODE_HH;
    case SgbmMode::kThreeWay:
      return cv::StereoSGBM::MODE_SGBM_3WAY;
    case SgbmMode::kSinglePass:
    case SgbmMode::kAuto:
      break;
  }
  return cv::StereoSGBM::MODE_SGBM;
}

// Mean of the bands; NaN where any band is not finite.
std::vector<float> Gray(const io::Image& im) {
  const std::size_t n = std::size_t(im.width) * std::size_t(im.height);
  std::vector<float> g(n, 0.0f);
  for (int b = 0; b < im.bands; ++b) {
    const float* p = im.plane(b);
    for (std::size_t i = 0; i < n; ++i) g[i] += p[i];
  }
  for (float& v : g) v = std::isfinite(v) ? v / float(im.bands) : std::nanf("");
  return g;
}

double Quantile(std::vector<float>* v, double q) {
  const std::size_t k = std::min(v->size() - 1, std::size_t(std::floor(q * double(v->size() - 1) + 0.5)));
  std::nth_element(v->begin(), v->begin() + std::ptrdiff_t(k), v->end());
  return (*v)[k];
}

// NaN pixels take grey level `fill`.
cv::Mat Quantise(const std::vector<float>& g, int width, int height, double lo, double hi, std::uint8_t fill) {
  cv::Mat out(height, width, CV_8U);
  const double scale = hi > lo ? 255.0 / (hi - lo) : 0.0;
  for (int r = 0; r < height; ++r) {
    auto* row = out.ptr<std::uint8_t>(r);
    for (int c = 0; c < width; ++c) {
      const float v = g[std::size_t(r) * std::size_t(width) + std::size_t(c)];
      row[c] = std::isfinite(v) ? std::uint8_t(std::clamp((v - lo) * scale + 0.5, 0.0, 255.0)) : fill;
    }
  }
  return out;
}

}  // namespace

int PadColumns(const SgbmPlan& plan) {
  return std::max(std::abs(plan.min_disparity), std::abs(plan.min_disparity + plan.num_disparities)) + 1;
}

std::int64_t DisparityMap::ValidCount() const {
  return std::count_if(d.begin(), d.end(), [](float v) { return std::isfinite(v); });
}

double DisparityMap::ValidFraction() const { return d.empty() ? 0.0 : double(ValidCount()) / double(d.size()); }

const char* ModeName(SgbmMode mode) {
  switch (mode) {
    case SgbmMode::kAuto:
      return "auto";
    case SgbmMode::kFull8Path:
      return "full-8-path";
    case SgbmMode::kSinglePass:
      return "single-pass";
    case SgbmMode::kThreeWay:
      return "3-way";
  }
  return "?";
}

void SgbmOptions::Check() const {
  SATSPLAT_CHECK_OPTION(block_size >= 1 && block_size <= 11 && block_size % 2 == 1, block_size,
                        "must be odd and in [1, 11]");
  SATSPLAT_CHECK_OPTION_GT(p1_per_area, 0);
  SATSPLAT_CHECK_OPTIONS_AGREE(p2_per_area > p1_per_area, p2_per_area, "must be > p1_per_area (OpenCV: P2 > P1)");
  SATSPLAT_CHECK_OPTION_RANGE(prefilter_cap, 1, 63);
  SATSPLAT_CHECK_OPTION_RANGE(uniqueness_ratio, 0, 100);
  SATSPLAT_CHECK_OPTION_GE(speckle_window_px, 0);
  SATSPLAT_CHECK_OPTION_GE(speckle_range_px, 1);
  SATSPLAT_CHECK_OPTION_FINITE_GE(left_right_max_diff_px, 0.0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(min_texture_std, 0.0);
  SATSPLAT_CHECK_OPTION_RANGE(quantile_low, 0.0, 1.0);
  SATSPLAT_CHECK_OPTION_RANGE(quantile_high, 0.0, 1.0);
  SATSPLAT_CHECK_OPTIONS_AGREE(quantile_low < quantile_high, quantile_low, "must be < quantile_high");
  if (fallback_mode == SgbmMode::kAuto || fallback_mode == SgbmMode::kFull8Path)
    throw OptionError("fallback_mode", fmt::format("must be a row-wise mode (single-pass or 3-way), got {}",
                                                   ModeName(fallback_mode)));
  SATSPLAT_CHECK_OPTION(std::isfinite(max_memory_mb) && max_memory_mb > 0, max_memory_mb,
                        "must be finite and > 0");
}

void OpenCvDisparityWindow(const DisparityRange& range, int* min_disparity, int* num_disparities) {
  // OpenCV searches left - right = -d in [min_disparity, min_disparity + num_disparities - 1] and gives no
  // sub-pixel fit at the window's ends: one pixel to spare on each side.
  const int lo = int(std::floor(-range.max)) - 1;
  const int hi = int(std::ceil(-range.min)) + 1;
  const int n = hi - lo + 1;
  *min_disparity = lo;
  *num_disparities = (n + 15) / 16 * 16;
}

double SgbmMemoryBytes(SgbmMode mode, int width, int height, int num_disparities, int block_size) {
  const double row = double(width) * double(num_disparities) * 2.0;  // one row of 16-bit costs
  // The inputs, both raw disparity maps and the output, about 16 bytes per pixel.
  const double images = 16.0 * double(width) * double(height);
  switch (mode) {
    case SgbmMode::kFull8Path:
      // Cost C and aggregate S (16 bits each) for every pixel and disparity, plus the row buffers.
      return 2.0 * row * double(height) + row * double(block_size + kRowBuffersBeyondBlock) + images;
    case SgbmMode::kThreeWay:
      // Each thread keeps its own row buffers.
      return row * double(block_size + kRowBuffersBeyondBlock) * double(std::max(1, cv::getNumThreads())) + images;
    case SgbmMode::kSinglePass:
    case SgbmMode::kAuto:
      break;
  }
  return row * double(block_size + kRowBuffersBeyondBlock) + images;
}

SgbmPlan PlanSgbm(int width, int height, const DisparityRange& range, const SgbmOptions& options) {
  if (!(std::isfinite(range.min) && std::isfinite(range.max)) || range.min > range.max)
    Fail("disparity range [{}, {}] is empty or not finite", range.min, range.max);
  SgbmPlan plan;
  if (std::max(std::abs(range.min), std::abs(range.max)) > kMaxAbsDisparityPx)
    Fail("disparity range [{}, {}] px exceeds the {} px that OpenCV's 16-bit fixed-point disparities hold",
         range.min, range.max, kMaxAbsDisparityPx);
  OpenCvDisparityWindow(range, &plan.min_disparity, &plan.num_disparities);
  const double budget = options.max_memory_mb * kMb;
  const int padded = width + 2 * PadColumns(plan);
  const auto bytes = [&](SgbmMode m) {
    return SgbmMemoryBytes(m, padded, height, plan.num_disparities, options.block_size);
  };
  if (options.mode == SgbmMode::kAuto) {
    plan.mode = bytes(SgbmMode::kFull8Path) <= budget ? SgbmMode::kFull8Path : options.fallback_mode;
  } else {
    plan.mode = options.mode;
  }
  plan.memory_mb = bytes(plan.mode) / kMb;
  if (plan.memory_mb * kMb > budget)
    Fail(
        "semi-global matching of {} x {} px over {} disparities (range [{:.2f}, {:.2f}] px) needs {:.0f} MB in "
        "the {} mode, more than the {:.0f} MB allowed (max_memory_mb): match a smaller window or narrow the "
        "disparity range",
        width, height, plan.num_disparities, range.min, range.max, plan.memory_mb, ModeName(plan.mode),
        options.max_memory_mb);
  return plan;
}

SgbmMatcher::SgbmMatcher(const SgbmOptions& options) : options_(options) { options_.Check(); }

DisparityMap SgbmMatcher::Match(const io::Image& left, const io::Image& right, const DisparityRange& range) {
  if (left.width != right.width || left.height != right.height)
    Fail("matching needs rectified images of one size, got {} x {} and {} x {}", left.width, left.height,
         right.width, right.height);
  if (left.bands < 1 || right.bands < 1 || left.width < 1 || left.height < 1)
    Fail("matching needs non-empty images, got {} x {} x {}", left.width, left.height, left.bands);
  const int w = left.width, h = left.height;
  report_ = SgbmReport{};
  report_.plan = PlanSgbm(w, h, range, options_);
  const SgbmPlan& plan = report_.plan;

  // Shared 8-bit quantisation.
  const std::vector<float> gl = Gray(left), gr = Gray(right);
  std::vector<float> pooled;
  pooled.reserve(gl.size() + gr.size());
  for (float v : gl)
    if (std::isfinite(v)) pooled.push_back(v);
  for (float v : gr)
    if (std::isfinite(v)) pooled.push_back(v);
  DisparityMap out;
  out.width = w, out.height = h;
  out.d.assign(std::size_t(w) * std::size_t(h), std::nanf(""));
  if (pooled.empty()) return out;
  report_.quantise_low = Quantile(&pooled, options_.quantile_low);
  report_.quantise_high = Quantile(&pooled, options_.quantile_high);
  // No-data pixels (outside the source window) take the median grey: a flat area without matches and without
  // the strong edge that black would put into its neighbours' costs.
  const double median = Quantile(&pooled, 0.5);
  const double span = report_.quantise_high - report_.quantise_low;
  const auto fill =
      std::uint8_t(span > 0 ? std::clamp((median - report_.quantise_low) * 255.0 / span + 0.5, 0.0, 255.0) : 0.0);
  const cv::Mat l8 = Quantise(gl, w, h, report_.quantise_low, report_.quantise_high, fill);
  const cv::Mat r8 = Quantise(gr, w, h, report_.quantise_low, report_.quantise_high, fill);

  const int area = options_.block_size * options_.block_size;  // one channel
  // OpenCV's own left-right test (from the left pass's cost volume, whole pixels; a non-positive value means 1,
  // not off) runs with the check and is pushed out of reach without it.
  const int disp12_max_diff =
      options_.left_right_check ? std::max(1, int(std::ceil(options_.left_right_max_diff_px))) : kNoDisp12Check;
  auto sgbm = cv::StereoSGBM::create(plan.min_disparity, plan.num_disparities, options_.block_size,
                                     options_.p1_per_area * area, options_.p2_per_area * area, disp12_max_diff,
                                     options_.prefilter_cap, options_.uniqueness_ratio, options_.speckle_window_px,
                                     options_.speckle_range_px, CvMode(plan.mode));
  // OpenCV leaves the left columns whose whole window does not fall in the right image without a disparity
  // (numDisparities columns, a quarter of a small tile): both images are widened by replicated border columns
  // so that every column is searched, and matches into the border are rejected below.
  const int pad = PadColumns(plan);
  cv::Mat l8p, r8p;
  cv::copyMakeBorder(l8, l8p, 0, 0, pad, pad, cv::BORDER_REPLICATE);
  cv::copyMakeBorder(r8, r8p, 0, 0, pad, pad, cv::BORDER_REPLICATE);
  const cv::Rect inside(pad, 0, w, h);
  cv::Mat disp_l;
  {
    cv::Mat full;
    sgbm->compute(l8p, r8p, full);  // CV_16S, (left - right) * 16
    disp_l = full(inside).clone();
  }
  const int invalid_below = plan.min_disparity * kDispScale;
  cv::Mat disp_r;
  if (options_.left_right_check) {
    // The right image's disparities: match the mirrored pair (mirrored right as left). A right pixel xr then gets
    // xl - xr, the same sign and window as the left pass.
    cv::Mat lf, rf, df;
    cv::flip(r8p, lf, 1);
    cv::flip(l8p, rf, 1);
    sgbm->compute(lf, rf, df);
    cv::flip(df, lf, 1);
    disp_r = lf(inside).clone();
  }

  // Local standard deviation of the left image over the matching window.
  cv::Mat texture_std;
  if (options_.min_texture_std > 0) {
    cv::Mat f, mean, mean_sq;
    l8.convertTo(f, CV_32F);
    const cv::Size win(options_.block_size, options_.block_size);
    cv::boxFilter(f, mean, CV_32F, win, cv::Point(-1, -1), true, cv::BORDER_REFLECT);
    cv::boxFilter(f.mul(f), mean_sq, CV_32F, win, cv::Point(-1, -1), true, cv::BORDER_REFLECT);
    cv::Mat var = mean_sq - mean.mul(mean);
    cv::max(var, 0.0, var);
    cv::sqrt(var, texture_std);
  }
  const auto finite_at = [&](const std::vector<float>& g, int r, int c) {
    return c >= 0 && c < w && std::isfinite(g[std::size_t(r) * std::size_t(w) + std::size_t(c)]);
  };
  const short invalid = short(invalid_below - kDispScale);
  for (int r = 0; r < h; ++r) {
    auto* dl = disp_l.ptr<short>(r);
    const short* dr = options_.left_right_check ? disp_r.ptr<short>(r) : nullptr;
    for (int c = 0; c < w; ++c) {
      if (dl[c] < invalid_below) {
        dl[c] = invalid;
        continue;
      }
      ++report_.matched;
      const double d = -double(dl[c]) / kDispScale;  // rectify.h convention
      const int cr = int(std::lround(double(c) + d));
      bool ok = finite_at(gl, r, c) && finite_at(gr, r, cr);
      if (ok && !texture_std.empty() && double(texture_std.at<float>(r, c)) < options_.min_texture_std) {
        ok = false;
        ++report_.textureless;
      }
      if (ok && dr != nullptr) {
        ok = dr[cr] >= invalid_below &&
             std::abs(d + double(dr[cr]) / kDispScale) <= options_.left_right_max_diff_px;
        if (!ok) ++report_.lr_rejected;
      }
      if (!ok) dl[c] = invalid;
    }
  }
  // The check leaves fragments of regions it cut: remove the small ones again.
  if (options_.speckle_window_px > 0)
    cv::filterSpeckles(disp_l, invalid, options_.speckle_window_px, options_.speckle_range_px * kDispScale);
  for (int r = 0; r < h; ++r) {
    const short* dl = disp_l.ptr<short>(r);
    for (int c = 0; c < w; ++c)
      if (dl[c] >= invalid_below)
        out.d[std::size_t(r) * std::size_t(w) + std::size_t(c)] = -float(dl[c]) / kDispScale;
  }
  report_.valid = out.ValidCount();
  return out;
}

}  // namespace satsplat::photogrammetry
