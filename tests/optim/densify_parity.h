#pragma once
// The checks of an implementation of densification's selection plan against SelectForDensify (densify.h), shared
// by the host run of densify_kernels.h (densify_kernels_test.cc) and the device's (densify_cuda_test.cc): surfels
// with opacities around the prune threshold, scales around the split size, statistics around the gradient
// threshold (some never seen), under caps that bind before, inside and after the candidates.
#include <gtest/gtest.h>

#include <functional>
#include <random>
#include <vector>

#include "optim/adam.h"
#include "optim/densify.h"
#include "optim/model.h"
#include "util/rng.h"

namespace satsplat::optim::testing {

// The selection and the next array's sources (keep, clone, split, split: GradientDensify's order).
using DensifySelector = std::function<DensifySelection(const splat::Surfels<float>&, const splat::DensifyStats&,
                                                       const DensifyOptions&, long long, std::vector<int>*)>;

struct DensifyCase {
  splat::Surfels<float> surfels;
  splat::DensifyStats stats;
  DensifyOptions options;
};

inline DensifyCase MakeDensifyCase(int n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  DensifyCase c;
  c.surfels.Resize(n, 3);
  std::normal_distribution<double> normal(0, 1);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < 3; ++j) c.surfels.means_in_tile(i, j) = float(10 * normal(rng));
    for (int j = 0; j < 4; ++j) c.surfels.quats(i, j) = float(normal(rng));  // not normalised
    for (int j = 0; j < 3; ++j) c.surfels.features(i, j) = float(u(rng));
  }
  c.stats.Reset(n);
  for (int i = 0; i < n; ++i) {
    // Opacities 1e-3 .. 0.6 around prune_opacity 5e-3; scales 0.2 .. 3 m around split_scale_m 1 m.
    c.surfels.opacity_logits(i) = float(Logit(std::exp(std::log(1e-3) + u(rng) * std::log(600.0))));
    c.surfels.log_scales(i, 0) = float(std::log(0.2) + u(rng) * std::log(15.0));
    c.surfels.log_scales(i, 1) = float(std::log(0.2) + u(rng) * std::log(15.0));
    c.stats.visible_count[std::size_t(i)] = u(rng) < 0.1 ? 0 : 1 + int(u(rng) * 5);
    c.stats.grad2d_norm_sum[std::size_t(i)] =
        c.stats.visible_count[std::size_t(i)] * c.options.grad_threshold * 2 * u(rng);
  }
  return c;
}

inline void ExpectDensifySelectionParity(const DensifySelector& select, std::uint64_t seed) {
  const DensifyCase c = MakeDensifyCase(2000, seed);
  const DensifySelection all = SelectForDensify(c.surfels, c.stats, c.options, 1LL << 40);
  const long long candidates = static_cast<long long>(all.clone.size() + all.split.size());
  ASSERT_GT(all.clone.size(), 50u);
  ASSERT_GT(all.split.size(), 50u);
  ASSERT_LT(all.keep.size(), 2000u - all.split.size());  // some pruned
  const long long n = c.surfels.size();
  for (const long long cap : {n - 5, n + candidates / 2, n + candidates, n + candidates + 100}) {
    SCOPED_TRACE(cap);
    const DensifySelection cpu = SelectForDensify(c.surfels, c.stats, c.options, cap);
    std::vector<int> sources;
    const DensifySelection got = select(c.surfels, c.stats, c.options, cap, &sources);
    EXPECT_EQ(got.keep, cpu.keep);
    EXPECT_EQ(got.clone, cpu.clone);
    EXPECT_EQ(got.split, cpu.split);
    std::vector<int> expected = cpu.keep;
    expected.insert(expected.end(), cpu.clone.begin(), cpu.clone.end());
    expected.insert(expected.end(), cpu.split.begin(), cpu.split.end());
    expected.insert(expected.end(), cpu.split.begin(), cpu.split.end());
    EXPECT_EQ(sources, expected);
    if (cap == n + candidates / 2) {
      EXPECT_EQ(static_cast<long long>(cpu.clone.size() + cpu.split.size()), candidates / 2) << "the cap binds";
    }
  }
}

// GradientDensify on a MakeDensifyCase scene with two moment groups, under a cap that binds half-way through the
// candidates; its result is what a device's whole densification must reproduce.
inline constexpr int kDensifyWidths[2] = {3, 1};
inline constexpr std::uint64_t kDensifyRngSeed = 11;
struct DensifyRun {
  splat::Surfels<float> before, after;
  splat::DensifyStats stats;
  DensifyOptions options;
  long long cap = 0;
  std::vector<AdamGroup> groups_before, groups_after;
};

inline DensifyRun RunGradientDensify(std::uint64_t seed) {
  DensifyCase c = MakeDensifyCase(1500, seed);
  DensifyRun run;
  run.before = c.surfels;
  run.options = c.options;
  run.options.every = 100;
  run.options.start = 100;
  const int n = c.surfels.size();
  // One view whose raw statistics the interval takes as they are (loss_pixels = 2 x reference_image_px).
  GradientDensify cpu(run.options);
  *cpu.BeforeBackward(n) = c.stats;
  cpu.AfterBackward({0, 2 * run.options.reference_image_px});
  run.stats = cpu.stats();
  const DensifySelection all = SelectForDensify(c.surfels, run.stats, run.options, 1LL << 40);
  const int candidates = int(all.clone.size() + all.split.size());
  EXPECT_GT(candidates, 100);
  const int initial = int((n + candidates / 2) / run.options.max_growth);
  run.cap = static_cast<long long>(run.options.max_growth * initial);
  std::mt19937_64 rng(seed + 1);
  std::normal_distribution<double> normal(0, 1);
  run.groups_before.resize(2);
  for (int g = 0; g < 2; ++g) {
    for (int k = 0; k < n * kDensifyWidths[g]; ++k) {
      run.groups_before[std::size_t(g)].m.push_back(normal(rng));
      run.groups_before[std::size_t(g)].v.push_back(std::abs(normal(rng)));
    }
  }
  run.groups_after = run.groups_before;
  run.after = c.surfels;
  Rng densify_rng(kDensifyRngSeed);
  cpu.StepEnd(100,
              DensifyTarget{&run.after,
                            {{&run.groups_after[0], kDensifyWidths[0]}, {&run.groups_after[1], kDensifyWidths[1]}},
                            initial,
                            &densify_rng});
  return run;
}

// The next surfels and moments against GradientDensify's: the same operations (densify_math.h), so to the bit,
// but for the split children's means within `means_relative` where the maths library differs (a device's exp may
// round the scale a unit in the last place apart from the host's; 0: exact).
inline void ExpectSameDensify(const DensifyRun& run, const splat::Surfels<float>& out,
                              const std::vector<AdamGroup>& groups, double means_relative = 0) {
  ASSERT_EQ(out.size(), run.after.size());
  if (means_relative == 0) {
    EXPECT_EQ(out.means_in_tile, run.after.means_in_tile);
  } else {
    const auto diff = (out.means_in_tile - run.after.means_in_tile).array().abs().cast<double>();
    EXPECT_TRUE((diff <= means_relative * (1.0 + run.after.means_in_tile.array().abs().cast<double>())).all());
  }
  EXPECT_EQ(out.quats, run.after.quats);
  EXPECT_EQ(out.log_scales, run.after.log_scales);
  EXPECT_EQ(out.opacity_logits, run.after.opacity_logits);
  EXPECT_EQ(out.features, run.after.features);
  ASSERT_EQ(groups.size(), run.groups_after.size());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    EXPECT_EQ(groups[g].m, run.groups_after[g].m) << "group " << g;
    EXPECT_EQ(groups[g].v, run.groups_after[g].v) << "group " << g;
  }
  EXPECT_NE(out.size(), run.before.size()) << "the densification changed nothing: the check would be empty";
}

}  // namespace satsplat::optim::testing
