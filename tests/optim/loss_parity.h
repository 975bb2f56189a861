#pragma once
// The checks of an implementation of the losses' per-pixel work against the CPU losses (float), shared by the
// device parity test (losses_cuda_test.cc: the CUDA executor) and the host run of the same kernels
// (loss_kernels_test.cc): values and gradients of the image loss (L1 + SSIM), the shadow and opacity entropies,
// the distortion, the Pearson depth loss and the normal consistency, with and without masks, at sizes below,
// around and above the SSIM window.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "optim/losses.h"

namespace satsplat::optim::testing {

using ImageF = splat::Image<float>;

// The implementation under test, with the signatures of losses_cuda.h less the device.
struct LossImplementation {
  std::function<double(const ImageF&, const ImageF&, const ImageF*, double, ImageF*)> image;
  std::function<double(const ImageF&, const ImageF*, ImageF*)> shadow_entropy, distortion;
  std::function<double(const Eigen::VectorXf&, Eigen::VectorXf*)> opacity_entropy;
  std::function<double(const ImageF&, const ImageF&, const ImageF*, ImageF*)> pearson;
  std::function<double(const ImageF&, const ImageF&, const ImageF&, const splat::AffineCamera&, const ImageF*,
                       ImageF*, ImageF*, ImageF*)>
      normal;
};

// The parity bound for float outputs: relative to the largest magnitude of the CPU's.
inline constexpr double kParityRelative = 1e-4;

inline ImageF RandomImage(int channels, int height, int width, float lo, float hi, std::mt19937_64& rng) {
  std::uniform_real_distribution<float> u(lo, hi);
  ImageF im(channels, height, width);
  for (float& v : im.data) v = u(rng);
  return im;
}

// A mask with zeros, negative values (weight 0) and fractional weights.
inline ImageF RandomMask(int height, int width, std::mt19937_64& rng) {
  ImageF m = RandomImage(1, height, width, -0.5f, 1.5f, rng);
  for (float& v : m.data) v = std::min(v, 1.0f);
  return m;
}

inline void ExpectClose(const std::string& what, const float* got, const float* cpu, std::size_t n,
                        double relative) {
  double scale = 0, worst = 0;
  for (std::size_t i = 0; i < n; ++i) scale = std::max(scale, double(std::abs(cpu[i])));
  ASSERT_GT(scale, 0) << what << ": the CPU's gradient is zero (the check would pass for anything)";
  for (std::size_t i = 0; i < n; ++i) worst = std::max(worst, double(std::abs(got[i] - cpu[i])));
  EXPECT_LE(worst, relative * scale) << what << ": largest difference " << worst << " of " << scale;
}
inline void ExpectClose(const std::string& what, const ImageF& got, const ImageF& cpu, double relative) {
  ASSERT_EQ(got.data.size(), cpu.data.size()) << what;
  ExpectClose(what, got.data.data(), cpu.data.data(), cpu.data.size(), relative);
}
inline void ExpectValueClose(const std::string& what, double got, double cpu, double relative) {
  EXPECT_NEAR(got, cpu, relative * std::max(1e-3, std::abs(cpu))) << what;
}

struct ParityShape {
  int channels, height, width;
};
// Below the window (3 px), one window (11), and beyond it with odd sizes.
inline const std::vector<ParityShape>& ParityShapes() {
  static const std::vector<ParityShape> shapes = {{3, 5, 3}, {1, 11, 11}, {3, 37, 53}, {3, 64, 70}};
  return shapes;
}

inline std::string ShapeName(const ParityShape& s, bool masked) {
  return std::to_string(s.channels) + "x" + std::to_string(s.height) + "x" + std::to_string(s.width) +
         (masked ? " masked" : "");
}

inline void ExpectImageLossParity(const LossImplementation& impl, std::uint64_t seed, double relative) {
  std::mt19937_64 rng(seed);
  for (const ParityShape& s : ParityShapes()) {
    for (const bool masked : {false, true}) {
      const ImageF pred = RandomImage(s.channels, s.height, s.width, 0, 1, rng);
      const ImageF target = RandomImage(s.channels, s.height, s.width, 0, 1, rng);
      const ImageF mask = RandomMask(s.height, s.width, rng);
      const ImageF* m = masked ? &mask : nullptr;
      for (const double lambda : {0.0, kLambdaSsim, 1.0}) {
        SCOPED_TRACE(ShapeName(s, masked) + ", lambda_ssim " + std::to_string(lambda));
        ImageF g_cpu, g_got;
        const double cpu = ImageLoss(pred, target, m, lambda, &g_cpu);
        const double got = impl.image(pred, target, m, lambda, &g_got);
        ExpectValueClose("value", got, cpu, relative);
        ExpectClose("gradient", g_got, g_cpu, relative);
        EXPECT_EQ(impl.image(pred, target, m, lambda, nullptr), got) << "the value without the gradient";
      }
    }
  }
}

inline void ExpectPerPixelParity(const LossImplementation& impl, std::uint64_t seed, double relative) {
  std::mt19937_64 rng(seed);
  for (const ParityShape& s : ParityShapes()) {
    for (const bool masked : {false, true}) {
      SCOPED_TRACE(ShapeName(s, masked));
      const ImageF mask = RandomMask(s.height, s.width, rng);
      const ImageF* m = masked ? &mask : nullptr;
      // Visibilities inside and at the clamp (exact 0 and 1 have a zero gradient).
      ImageF v = RandomImage(s.channels, s.height, s.width, 0, 1, rng);
      v.data[0] = 0.0f;
      v.data.back() = 1.0f;
      ImageF g_cpu, g_got;
      ExpectValueClose("shadow entropy", impl.shadow_entropy(v, m, &g_got), ShadowEntropyLoss(v, m, &g_cpu),
                       relative);
      ExpectClose("shadow entropy gradient", g_got, g_cpu, relative);
      const ImageF d = RandomImage(1, s.height, s.width, 0, 3, rng);
      ExpectValueClose("distortion", impl.distortion(d, m, &g_got), DistortionLoss(d, m, &g_cpu), relative);
      ExpectClose("distortion gradient", g_got, g_cpu, relative);
      const ImageF r = RandomImage(1, s.height, s.width, -5, 40, rng);
      ImageF mono = r;
      std::uniform_real_distribution<float> noise(-4, 4);
      for (float& x : mono.data) x = 0.5f * x + noise(rng);
      ExpectValueClose("pearson", impl.pearson(r, mono, m, &g_got), PearsonDepthLoss(r, mono, m, &g_cpu),
                       relative);
      ExpectClose("pearson gradient", g_got, g_cpu, relative);
    }
  }
}

inline void ExpectOpacityEntropyParity(const LossImplementation& impl, std::uint64_t seed, double relative) {
  std::mt19937_64 rng(seed);
  for (const int n : {1, 4095, 4097, 100001}) {
    SCOPED_TRACE(n);
    Eigen::VectorXf logits(n);
    std::normal_distribution<float> normal(0, 4);
    for (Eigen::Index i = 0; i < n; ++i) logits[i] = normal(rng);
    logits[0] = 0;  // the entropy's maximum, a zero gradient
    Eigen::VectorXf g_cpu, g_got;
    ExpectValueClose("value", impl.opacity_entropy(logits, &g_got), OpacityEntropyLoss(logits, &g_cpu), relative);
    ASSERT_EQ(g_got.size(), n);
    if (n > 1) ExpectClose("gradient", g_got.data(), g_cpu.data(), std::size_t(n), relative);
  }
}

// A constant depth map and a mask without weight give the CPU's defined values (1 and 0) with zero gradients.
inline void ExpectDegenerateParity(const LossImplementation& impl, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const ImageF r = RandomImage(1, 20, 30, 0, 10, rng);
  ImageF flat(1, 20, 30);
  std::fill(flat.data.begin(), flat.data.end(), 2.5f);
  ImageF none(1, 20, 30);  // every weight 0
  ImageF g;
  auto zero = [](const ImageF& im) {
    return std::all_of(im.data.begin(), im.data.end(), [](float v) { return v == 0.0f; });
  };
  EXPECT_EQ(impl.pearson(r, flat, nullptr, &g), 1.0);
  EXPECT_TRUE(zero(g));
  EXPECT_EQ(impl.pearson(r, r, &none, &g), 1.0);
  const ImageF pred = RandomImage(3, 20, 30, 0, 1, rng), target = RandomImage(3, 20, 30, 0, 1, rng);
  EXPECT_EQ(impl.image(pred, target, &none, kLambdaSsim, &g), 0.0);
  EXPECT_EQ(g.data.size(), pred.data.size());
  EXPECT_TRUE(zero(g));
}

// NormalConsistencyLoss of random blended normals, alphas and altitudes under an oblique skewed camera, with every
// gradient, at the shapes above and one row (no difference along rows).
inline void ExpectNormalConsistencyParity(const LossImplementation& impl, std::uint64_t seed, double relative) {
  std::mt19937_64 rng(seed);
  std::vector<ParityShape> shapes = ParityShapes();
  shapes.push_back({1, 1, 9});
  for (const ParityShape& s : shapes) {
    for (const bool masked : {false, true}) {
      SCOPED_TRACE(ShapeName(s, masked));
      splat::AffineCamera camera;
      camera.W << 0.9, 0.1, 0.3, -0.05, 0.8, -0.4;
      camera.b = Eigen::Vector2d(0.5 * s.width, 0.5 * s.height);
      camera.width = s.width;
      camera.height = s.height;
      const ImageF blend = RandomImage(3, s.height, s.width, -1, 1, rng);
      const ImageF alpha = RandomImage(1, s.height, s.width, 0, 1, rng);
      const ImageF altitude = RandomImage(1, s.height, s.width, 0, 20, rng);
      const ImageF mask = RandomMask(s.height, s.width, rng);
      const ImageF* m = masked ? &mask : nullptr;
      ImageF gn_cpu, ga_cpu, galt_cpu, gn, ga, galt;
      const double cpu = NormalConsistencyLoss(blend, alpha, altitude, camera, m, &gn_cpu, &ga_cpu, &galt_cpu);
      const double got = impl.normal(blend, alpha, altitude, camera, m, &gn, &ga, &galt);
      ExpectValueClose("value", got, cpu, relative);
      ExpectClose("normal gradient", gn, gn_cpu, relative);
      ExpectClose("alpha gradient", ga, ga_cpu, relative);
      ExpectClose("altitude gradient", galt, galt_cpu, relative);
      EXPECT_EQ(impl.normal(blend, alpha, altitude, camera, m, nullptr, nullptr, nullptr), got)
          << "the value without the gradients";
    }
  }
}

}  // namespace satsplat::optim::testing
