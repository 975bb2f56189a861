// The losses' per-pixel work on the CUDA device (losses_cuda.h) against the CPU losses, float (loss_parity.h).
// Skips where no CUDA device can be used; the input checks, which come before the device, run everywhere.
#include "optim/losses_cuda.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "loss_parity.h"
#include "splat/rasterizer_cuda.h"
#include "test_main.h"
#include "util/error.h"

namespace satsplat::optim {
namespace {

using testing::ImageF;

testing::LossImplementation OnDevice() {
  testing::LossImplementation impl;
  impl.image = [](const ImageF& p, const ImageF& t, const ImageF* m, double l, ImageF* g) {
    return ImageLossCuda(0, p, t, m, l, g);
  };
  impl.shadow_entropy = [](const ImageF& v, const ImageF* m, ImageF* g) {
    return ShadowEntropyLossCuda(0, v, m, g);
  };
  impl.distortion = [](const ImageF& d, const ImageF* m, ImageF* g) { return DistortionLossCuda(0, d, m, g); };
  impl.opacity_entropy = [](const Eigen::VectorXf& l, Eigen::VectorXf* g) {
    return OpacityEntropyLossCuda(0, l, g);
  };
  impl.pearson = [](const ImageF& r, const ImageF& mono, const ImageF* m, ImageF* g) {
    return PearsonDepthLossCuda(0, r, mono, m, g);
  };
  impl.normal = [](const ImageF& b, const ImageF& a, const ImageF& alt, const splat::AffineCamera& c,
                   const ImageF* m, ImageF* gn, ImageF* ga,
                   ImageF* galt) { return NormalConsistencyLossCuda(0, b, a, alt, c, m, gn, ga, galt); };
  return impl;
}

TEST(LossesCuda, TheImageLossAndItsGradientAreTheCpus) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectImageLossParity(OnDevice(), satsplat::testing::TestSeed(), testing::kParityRelative);
}

TEST(LossesCuda, ThePerPixelMeansAndTheirGradientsAreTheCpus) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectPerPixelParity(OnDevice(), satsplat::testing::TestSeed() + 1, testing::kParityRelative);
}

TEST(LossesCuda, TheOpacityEntropyAndItsGradientAreTheCpus) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectOpacityEntropyParity(OnDevice(), satsplat::testing::TestSeed() + 2, testing::kParityRelative);
}

TEST(LossesCuda, TheNormalConsistencyAndItsGradientsAreTheCpus) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectNormalConsistencyParity(OnDevice(), satsplat::testing::TestSeed() + 5, testing::kParityRelative);
}

TEST(LossesCuda, AConstantDepthMapAndAnEmptyMaskGiveTheCpusDefinedValues) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectDegenerateParity(OnDevice(), satsplat::testing::TestSeed() + 3);
}

// The shape checks come before the device: they run (and must fail clearly) everywhere.
TEST(LossesCuda, InconsistentInputsFailNamingTheFunction) {
  const ImageF a(3, 8, 9), b(3, 8, 10), mask(1, 9, 9), two(2, 8, 9);
  auto message = [](auto f) {
    try {
      f();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([&] { ImageLossCuda(0, a, b, nullptr, 0.2, nullptr); }).find("ImageLossCuda: target"),
            std::string::npos);
  EXPECT_NE(message([&] { ImageLossCuda(0, a, a, &mask, 0.2, nullptr); }).find("ImageLossCuda: mask"),
            std::string::npos);
  EXPECT_NE(message([&] { ImageLossCuda(0, a, a, nullptr, 1.5, nullptr); }).find("lambda_ssim"),
            std::string::npos);
  EXPECT_NE(message([&] { ImageLossCuda(0, ImageF(), ImageF(), nullptr, 0.2, nullptr); }).find("pred"),
            std::string::npos);
  EXPECT_NE(message([&] { PearsonDepthLossCuda(0, two, two, nullptr, nullptr); }).find("PearsonDepthLossCuda"),
            std::string::npos);
  EXPECT_NE(message([&] { ShadowEntropyLossCuda(0, a, &mask, nullptr); }).find("ShadowEntropyLossCuda: mask"),
            std::string::npos);
  splat::AffineCamera flat;  // looks along the ground: no altitude
  flat.W << 1, 0, 0, 0, 0, 1;
  flat.width = 9;
  flat.height = 8;
  const ImageF one(1, 8, 9), three(3, 8, 9);
  EXPECT_NE(message([&] {
              NormalConsistencyLossCuda(0, three, one, one, flat, nullptr, nullptr, nullptr, nullptr);
            }).find("NormalConsistencyLossCuda: camera W's x-y block is singular"),
            std::string::npos);
  EXPECT_NE(message([&] {
              NormalConsistencyLossCuda(0, one, one, one, flat, nullptr, nullptr, nullptr, nullptr);
            }).find("normal_blend"),
            std::string::npos);
  Eigen::VectorXf bad(3);
  bad << 0.0f, std::nanf(""), 1.0f;
  EXPECT_NE(message([&] { OpacityEntropyLossCuda(0, bad, nullptr); }).find("logit 1"), std::string::npos);
}

}  // namespace
}  // namespace satsplat::optim
