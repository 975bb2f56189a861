// Densification's device kernels and plan (densify_kernels.h) run on the host by an executor that loops
// (host_executor.h), against the CPU's selection (densify_parity.h) and accumulation: the code the CUDA executor
// launches, checked where there is no device.
#include "optim/densify_kernels.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "densify_parity.h"
#include "host_executor.h"
#include "test_main.h"
#include "util/rng.h"

namespace satsplat::optim {
namespace {

DensifySelection SelectOnHost(const splat::Surfels<float>& s, const splat::DensifyStats& stats,
                              const DensifyOptions& options, long long cap, std::vector<int>* source_of) {
  const long long n = s.size();
  std::vector<signed char> choice(static_cast<std::size_t>(n));
  std::vector<int> flags(std::size_t(3 * n)), sources(std::size_t(2 * n), -1);
  std::vector<long long> positions(std::size_t(3 * n));
  testing::HostExecutor e;
  const kernels::DensifyPlanCounts counts = kernels::DensifyPlanOn(
      e, n, s.opacity_logits.data(), s.log_scales.data(), stats.grad2d_norm_sum.data(), stats.visible_count.data(),
      DensifyRuleOf(options), cap, choice.data(), flags.data(), positions.data(), sources.data());
  DensifySelection out;
  for (long long i = 0; i < n; ++i) {
    const auto c = static_cast<DensifyChoice>(choice[std::size_t(i)]);
    if (c == DensifyChoice::kSplit) out.split.push_back(int(i));
    if (c == DensifyChoice::kClone) out.clone.push_back(int(i));
    if (c == DensifyChoice::kClone || c == DensifyChoice::kKeep) out.keep.push_back(int(i));
  }
  EXPECT_EQ(counts.kept, static_cast<long long>(out.keep.size()));
  EXPECT_EQ(counts.rows(), static_cast<long long>(out.keep.size() + out.clone.size() + 2 * out.split.size()));
  source_of->assign(sources.begin(), sources.begin() + counts.rows());
  return out;
}

TEST(DensifyKernels, ThePlanIsTheCpusSelectionOnTheHost) {
  testing::ExpectDensifySelectionParity(SelectOnHost, satsplat::testing::TestSeed());
}

TEST(DensifyKernels, TheStatisticsAccumulateAsGradientDensifysOnTheHost) {
  std::mt19937_64 rng(satsplat::testing::TestSeed() + 1);
  std::uniform_real_distribution<double> u(0, 1);
  const int n = 300;
  splat::DensifyStats view, interval;
  view.Reset(n);
  interval.Reset(n);
  for (int i = 0; i < n; ++i) {
    view.visible_count[std::size_t(i)] = u(rng) < 0.3 ? 0 : int(1 + 50 * u(rng));
    view.grad2d_norm_sum[std::size_t(i)] = view.visible_count[std::size_t(i)] ? 1e-3 * u(rng) : 0.0;
  }
  DensifyOptions o;
  GradientDensify cpu(o);
  for (const double loss_pixels : {1234.0, 800.0}) {  // two views: the second adds to the first
    *cpu.BeforeBackward(n) = view;
    cpu.AfterBackward({0, loss_pixels});
    testing::HostExecutor e;
    e.Launch(n, kernels::AccumulateViewStats{view.grad2d_norm_sum.data(), view.visible_count.data(), loss_pixels,
                                             o.reference_image_px, interval.grad2d_norm_sum.data(),
                                             interval.visible_count.data()});
  }
  EXPECT_EQ(interval.visible_count, cpu.stats().visible_count);
  EXPECT_EQ(interval.grad2d_norm_sum, cpu.stats().grad2d_norm_sum);  // the same operations: the same bits
}

// The whole densification on the host executor (the plan, then the next surfel array and the moments) against
// GradientDensify's (densify_parity.h).
TEST(DensifyKernels, TheNextSurfelsAndMomentsAreGradientDensifysOnTheHost) {
  const testing::DensifyRun run = testing::RunGradientDensify(satsplat::testing::TestSeed() + 2);
  const int n = run.before.size();
  std::vector<signed char> choice(static_cast<std::size_t>(n));
  std::vector<int> flags(std::size_t(3 * n)), sources(std::size_t(2 * n), -1);
  std::vector<long long> positions(std::size_t(3 * n));
  testing::HostExecutor e;
  const kernels::DensifyPlanCounts counts = kernels::DensifyPlanOn(
      e, n, run.before.opacity_logits.data(), run.before.log_scales.data(), run.stats.grad2d_norm_sum.data(),
      run.stats.visible_count.data(), DensifyRuleOf(run.options), run.cap, choice.data(), flags.data(),
      positions.data(), sources.data());
  ASSERT_GT(counts.split, 0);
  Rng draw_rng(testing::kDensifyRngSeed);
  std::vector<double> draws;
  for (long long k = 0; k < 4 * counts.split; ++k) draws.push_back(draw_rng.Normal(0, 1));
  splat::Surfels<float> in = run.before, out;
  out.Resize(int(counts.rows()), in.channels());
  const auto arrays = [](splat::Surfels<float>& x) {
    return kernels::SurfelArrays{x.means_in_tile.data(),  x.quats.data(),    x.log_scales.data(),
                                 x.opacity_logits.data(), x.features.data(), x.channels()};
  };
  e.Launch(counts.rows(), kernels::ApplyDensifyPlan{arrays(in), arrays(out), choice.data(), sources.data(),
                                                    draws.data(), counts.kept, counts.cloned, counts.split,
                                                    float(std::log(run.options.split_scale_divisor))});
  std::vector<AdamGroup> groups = run.groups_before;
  for (std::size_t g = 0; g < groups.size(); ++g) {
    for (std::vector<double>* v : {&groups[g].m, &groups[g].v}) {
      std::vector<double> next(std::size_t(counts.rows()) * std::size_t(testing::kDensifyWidths[g]));
      e.Launch(static_cast<long long>(next.size()),
               kernels::ApplyDensifyMoments{v->data(), next.data(), sources.data(), counts.kept,
                                            testing::kDensifyWidths[g]});
      *v = std::move(next);
    }
  }
  testing::ExpectSameDensify(run, out, groups);
}

}  // namespace
}  // namespace satsplat::optim
