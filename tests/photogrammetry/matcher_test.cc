#include "photogrammetry/matcher.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "test_main.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {
namespace {

constexpr int kW = 256, kH = 96;
constexpr int kStep = 128;  // first left column of the second surface

// A band-limited random texture, defined everywhere so that shifted copies are exact: a sum of sinusoids with
// random orientations, frequencies of 0.02 to 0.25 cycles per pixel and phases.
class Texture {
 public:
  explicit Texture(unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> f(0.02, 0.25), a(0, 2 * M_PI);
    for (int k = 0; k < 60; ++k) {
      const double fr = f(rng), th = a(rng);
      waves_.push_back({2 * M_PI * fr * std::cos(th), 2 * M_PI * fr * std::sin(th), a(rng)});
    }
  }
  double operator()(double x, double y) const {
    double v = 0;
    for (const auto& w : waves_) v += std::sin(w[0] * x + w[1] * y + w[2]);
    return 1000.0 + 40.0 * v;  // a 16-bit-like radiance
  }

 private:
  std::vector<std::array<double, 3>> waves_;
};

// The image whose pixel (col, row) is f(col, row).
io::Image Render(const std::function<double(double, double)>& f) {
  io::Image im(kW, kH, 1);
  for (int r = 0; r < kH; ++r)
    for (int c = 0; c < kW; ++c) im.at(0, r, c) = float(f(c, r));
  return im;
}

// A pair with disparity (rectify.h: right col = left col + d) d_near left of kStep and d_far from kStep on, the
// near surface (larger d) hiding the far one: the far surface's left columns [kStep, kStep + d_near - d_far) are
// occluded in the right image.
struct StepPair {
  io::Image left, right;
  double d_near, d_far;
  double Truth(int col) const { return col < kStep ? d_near : d_far; }
};
StepPair MakeStep(double d_near, double d_far, unsigned seed = 7) {
  const Texture t(seed);
  StepPair p{Render([&](double x, double y) { return t(x, y); }),
             Render([&](double u, double y) { return u < kStep + d_near ? t(u - d_near, y) : t(u - d_far, y); }),
             d_near, d_far};
  return p;
}

DisparityRange Range(double lo, double hi) {
  DisparityRange r;
  r.min = lo, r.max = hi;
  return r;
}

struct Accuracy {
  double median_error = 0, valid_fraction = 0, mean_d = 0;
};
// Over rows [8, kH - 8) and the columns where `keep(col)`.
Accuracy Score(const DisparityMap& m, const std::function<double(int)>& truth,
               const std::function<bool(int)>& keep) {
  std::vector<double> err;
  std::int64_t total = 0;
  double sum = 0;
  for (int r = 8; r < kH - 8; ++r)
    for (int c = 0; c < kW; ++c) {
      if (!keep(c)) continue;
      ++total;
      const float d = m.at(r, c);
      if (!std::isfinite(d)) continue;
      err.push_back(std::abs(d - truth(c)));
      sum += d;
    }
  Accuracy a;
  a.valid_fraction = total > 0 ? double(err.size()) / double(total) : 0;
  if (!err.empty()) {
    std::nth_element(err.begin(), err.begin() + std::ptrdiff_t(err.size() / 2), err.end());
    a.median_error = err[err.size() / 2];
    a.mean_d = sum / double(err.size());
  }
  return a;
}

// Columns away from the image borders and the step (and its occlusion).
bool Clear(int c, double d_max) {
  return c >= 12 && c < kW - 12 - int(std::ceil(d_max)) && std::abs(c - kStep) > 12;
}

TEST(SgbmMatcher, RecoversASubPixelStepWithTheRectifyConvention) {
  const StepPair p = MakeStep(7.5, 3.25);
  SgbmMatcher m;
  const DisparityMap d = m.Match(p.left, p.right, Range(-2.3, 11.6));
  ASSERT_EQ(d.width, kW);
  ASSERT_EQ(d.height, kH);
  const auto truth = [&](int c) { return p.Truth(c); };
  const Accuracy near = Score(d, truth, [](int c) { return c < kStep && Clear(c, 7.5); });
  const Accuracy far = Score(d, truth, [](int c) { return c >= kStep && Clear(c, 7.5); });
  std::printf("near: median error %.3f px, valid %.3f; far: median error %.3f px, valid %.3f; mode %s\n",
              near.median_error, near.valid_fraction, far.median_error, far.valid_fraction,
              ModeName(m.report().plan.mode));
  // Right col = left col + d with d > 0: OpenCV's own sign (left - right) would give -7.5 and -3.25.
  EXPECT_NEAR(near.mean_d, 7.5, 0.25);
  EXPECT_NEAR(far.mean_d, 3.25, 0.25);
  EXPECT_LT(near.median_error, 0.25);
  EXPECT_LT(far.median_error, 0.25);
  EXPECT_GT(near.valid_fraction, 0.9);
  EXPECT_GT(far.valid_fraction, 0.9);
  EXPECT_EQ(m.report().plan.mode, SgbmMode::kFull8Path);
  // The first columns are searched too (OpenCV alone leaves its window's width of them without disparity).
  const Accuracy border = Score(d, truth, [](int c) { return c >= 4 && c < 24; });
  std::printf("left border columns: median error %.3f px, valid %.3f\n", border.median_error,
              border.valid_fraction);
  EXPECT_GT(border.valid_fraction, 0.9);
  EXPECT_LT(border.median_error, 0.25);
}

TEST(SgbmMatcher, NegativeDisparitiesAndTheRowWiseModes) {
  // The right image shifted the other way: d = -6.5 everywhere.
  const Texture t(11);
  const io::Image left = Render([&](double x, double y) { return t(x, y); });
  const io::Image right = Render([&](double u, double y) { return t(u + 6.5, y); });
  for (SgbmMode mode : {SgbmMode::kFull8Path, SgbmMode::kSinglePass, SgbmMode::kThreeWay}) {
    SgbmOptions o;
    o.mode = mode;
    SgbmMatcher m(o);
    const DisparityMap d = m.Match(left, right, Range(-9.4, -1.2));
    const Accuracy a = Score(
        d, [](int) { return -6.5; }, [](int c) { return c >= 20 && c < kW - 12; });
    std::printf("%s: median error %.3f px, valid %.3f\n", ModeName(mode), a.median_error, a.valid_fraction);
    EXPECT_NEAR(a.mean_d, -6.5, 0.25) << ModeName(mode);
    EXPECT_LT(a.median_error, 0.25) << ModeName(mode);
    EXPECT_GT(a.valid_fraction, 0.9) << ModeName(mode);
    EXPECT_EQ(m.report().plan.mode, mode);
  }
}

TEST(SgbmMatcher, LeftRightCheckInvalidatesOccludedPixels) {
  // Occluded: left columns [kStep, kStep + 9.25); the inner ones. The uniqueness test and the speckle filter,
  // which also remove some occluded pixels, are off in both runs so that only the check differs.
  const StepPair p = MakeStep(12.5, 3.25);
  const auto occluded = [](int c) { return c >= kStep + 2 && c <= kStep + 7; };
  const auto visible = [](int c) { return c >= 12 && c < kW - 26 && std::abs(c - kStep) > 14; };
  const auto truth = [&](int c) { return p.Truth(c); };
  SgbmOptions with;
  with.uniqueness_ratio = 0;
  with.speckle_window_px = 0;
  SgbmOptions without = with;
  without.left_right_check = false;
  SgbmMatcher checked(with), unchecked(without);
  const DisparityMap on_map = checked.Match(p.left, p.right, Range(-2.3, 16.6));
  const DisparityMap off_map = unchecked.Match(p.left, p.right, Range(-2.3, 16.6));
  const Accuracy on = Score(on_map, truth, occluded), off = Score(off_map, truth, occluded);
  const Accuracy on_visible = Score(on_map, truth, visible);
  std::printf(
      "occluded columns valid: %.3f with the left-right check, %.3f without; visible valid %.3f; %lld "
      "rejected\n",
      on.valid_fraction, off.valid_fraction, on_visible.valid_fraction,
      static_cast<long long>(checked.report().lr_rejected));
  EXPECT_LT(on.valid_fraction, 0.05);
  EXPECT_GT(off.valid_fraction, 0.9);
  EXPECT_GT(on_visible.valid_fraction, 0.95);  // and it keeps what both images see
  EXPECT_GT(checked.report().lr_rejected, 0);
  EXPECT_EQ(unchecked.report().lr_rejected, 0);
}

TEST(SgbmMatcher, NeverClipsTheGivenRange) {
  // The window OpenCV searches covers every range with a pixel to spare, in multiples of 16, no wider than
  // needed.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-60, 60), wd(0, 50);
  for (int k = 0; k < 200; ++k) {
    const double lo = u(rng), hi = lo + wd(rng);
    int min_d = 0, num_d = 0;
    OpenCvDisparityWindow(Range(lo, hi), &min_d, &num_d);
    EXPECT_EQ(num_d % 16, 0);
    EXPECT_LE(min_d, -hi - 1) << lo << " " << hi;
    EXPECT_GE(min_d + num_d - 1, -lo + 1) << lo << " " << hi;
    EXPECT_LT(num_d, (hi - lo) + 4 + 16);
  }
  // A range 10.7 px wide whose top is just above the near surface's 7.5 px.
  const StepPair p = MakeStep(7.5, 3.25);
  SgbmMatcher m;
  const DisparityMap d = m.Match(p.left, p.right, Range(-3.1, 7.6));
  const Accuracy near = Score(
      d, [&](int c) { return p.Truth(c); }, [](int c) { return c < kStep && Clear(c, 7.5); });
  EXPECT_LT(near.median_error, 0.25);
  EXPECT_GT(near.valid_fraction, 0.9);
}

TEST(SgbmMatcher, TexturelessPairGivesAlmostNoDisparities) {
  const io::Image flat(kW, kH, 1, 812.0f);
  SgbmMatcher m;
  const DisparityMap d = m.Match(flat, flat, Range(-5, 5));
  std::printf("textureless valid fraction %.4f\n", d.ValidFraction());
  EXPECT_LT(d.ValidFraction(), 0.01);
}

TEST(SgbmMatcher, NoDataPixelsGetNoDisparity) {
  const StepPair p = MakeStep(5.0, 5.0);
  io::Image left = p.left;
  for (int r = 30; r < 60; ++r)
    for (int c = 40; c < 90; ++c) left.at(0, r, c) = std::nanf("");
  SgbmMatcher m;
  const DisparityMap d = m.Match(left, p.right, Range(0, 10));
  for (int r = 30; r < 60; ++r)
    for (int c = 40; c < 90; ++c) ASSERT_FALSE(std::isfinite(d.at(r, c))) << r << " " << c;
  EXPECT_GT(d.ValidFraction(), 0.5);
}

TEST(SgbmMatcher, MemoryBudgetPicksTheModeOrRefuses) {
  SgbmOptions o;
  const DisparityRange range = Range(0, 100);  // 102 disparities -> 112
  o.max_memory_mb = 4096;
  EXPECT_EQ(PlanSgbm(1000, 1000, range, o).mode, SgbmMode::kFull8Path);
  const double full_mb = PlanSgbm(1000, 1000, range, o).memory_mb;
  EXPECT_GT(full_mb, 4.0 * 1000 * 1000 * 112 / (1024.0 * 1024.0));  // cost and aggregate, 16 bits each
  o.max_memory_mb = full_mb / 2;
  const SgbmPlan fallback = PlanSgbm(1000, 1000, range, o);
  EXPECT_EQ(fallback.mode, SgbmMode::kSinglePass);
  EXPECT_LT(fallback.memory_mb, o.max_memory_mb);
  o.max_memory_mb = 1;
  try {
    PlanSgbm(1000, 1000, range, o);
    FAIL() << "no error";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("1000 x 1000"), std::string::npos) << msg;
    EXPECT_NE(msg.find("112 disparities"), std::string::npos) << msg;
    EXPECT_NE(msg.find("1 MB allowed"), std::string::npos) << msg;
  }
  // Match refuses before matching.
  const StepPair p = MakeStep(5.0, 5.0);
  o.max_memory_mb = 0.01;
  SgbmMatcher m(o);
  EXPECT_THROW(m.Match(p.left, p.right, Range(0, 10)), Error);
}

TEST(SgbmMatcher, BadInputsAndOptions) {
  SgbmOptions o;
  o.block_size = 4;
  EXPECT_THROW(o.Check(), OptionError);
  o = {};
  o.fallback_mode = SgbmMode::kFull8Path;
  EXPECT_THROW(o.Check(), OptionError);
  SgbmMatcher m;
  EXPECT_THROW(m.Match(io::Image(10, 10, 1), io::Image(11, 10, 1), Range(0, 1)), Error);
  EXPECT_THROW(m.Match(io::Image(10, 10, 1), io::Image(10, 10, 1), Range(3, 1)), Error);
  EXPECT_THROW(PlanSgbm(100, 100, Range(-10, 2500), SgbmOptions{}), Error);
}

}  // namespace
}  // namespace satsplat::photogrammetry
