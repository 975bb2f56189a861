// Densification's selection plan and statistics on the CUDA device (densify_cuda.h) against the CPU's
// (densify_parity.h). Skips where no CUDA device can be used; the input checks run everywhere.
#include "optim/densify_cuda.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <vector>

#include "densify_parity.h"
#include "splat/rasterizer_cuda.h"
#include "test_main.h"

namespace satsplat::optim {
namespace {

TEST(DensifyCuda, ThePlanIsTheCpusSelection) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectDensifySelectionParity(
      [](const splat::Surfels<float>& s, const splat::DensifyStats& st, const DensifyOptions& o, long long cap,
         std::vector<int>* src) { return SelectForDensifyCuda(0, s, st, o, cap, src); },
      satsplat::testing::TestSeed());
}

TEST(DensifyCuda, TheStatisticsAccumulateAsGradientDensifys) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const int n = 5000;
  splat::DensifyStats view, interval;
  view.Reset(n);
  interval.Reset(n);
  for (int i = 0; i < n; ++i) {
    view.visible_count[std::size_t(i)] = i % 3 == 0 ? 0 : 1 + i % 7;
    view.grad2d_norm_sum[std::size_t(i)] = 1e-6 * (i % 101);
  }
  DensifyOptions o;
  GradientDensify cpu(o);
  *cpu.BeforeBackward(n) = view;
  cpu.AfterBackward({0, 999.0});
  AccumulateViewStatsCuda(0, view, 999.0, o.reference_image_px, &interval);
  EXPECT_EQ(interval.visible_count, cpu.stats().visible_count);
  EXPECT_EQ(interval.grad2d_norm_sum, cpu.stats().grad2d_norm_sum);  // one multiply and divide: the same bits
}

TEST(DensifyCuda, TheNextSurfelsAndMomentsAreGradientDensifys) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const testing::DensifyRun run = testing::RunGradientDensify(satsplat::testing::TestSeed() + 2);
  splat::Surfels<float> s = run.before;
  std::vector<AdamGroup> groups = run.groups_before;
  Rng rng(testing::kDensifyRngSeed);
  DensifyCuda(0, run.stats, run.options, run.cap, &rng, &s,
              {{&groups[0], testing::kDensifyWidths[0]}, {&groups[1], testing::kDensifyWidths[1]}});
  testing::ExpectSameDensify(run, s, groups, 1e-6);
}

TEST(DensifyCuda, StatisticsOfAnotherSizeFail) {
  splat::Surfels<float> s;
  s.Resize(4, 3);
  splat::DensifyStats st;
  st.Reset(3);
  EXPECT_THROW(SelectForDensifyCuda(0, s, st, {}, 100, nullptr), std::invalid_argument);
  splat::DensifyStats other;
  other.Reset(4);
  EXPECT_THROW(AccumulateViewStatsCuda(0, st, 1.0, 800.0, &other), std::invalid_argument);
  Rng rng(1);
  EXPECT_THROW(DensifyCuda(0, st, {}, 100, &rng, &s, {}), std::invalid_argument);
}

}  // namespace
}  // namespace satsplat::optim
