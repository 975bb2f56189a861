#pragma once
// The checks of an implementation of densification's selection plan against SelectForDensify (densify.h), shared
// by the host run of densify_kernels.h (densify_kernels_test.cc) and the device's (densify_cuda_test.cc): surfels
// with opacities around the prune threshold, scales around the split size, statistics around the gradient
// threshold (some never seen), under caps that bind before, inside and after the candidates.
#include <gtest/gtest.h>

#include <functional>
#include <random>
#include <vector>

#include "optim/densify.h"
#include "optim/model.h"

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
  c.surfels.means_in_tile.setZero();
  c.surfels.quats.setZero();
  c.surfels.quats.col(0).setOnes();
  c.surfels.features.setZero();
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

}  // namespace satsplat::optim::testing
