// The device losses' kernels and sequences (loss_kernels.h) run on the host by an executor that loops over the
// elements, against the CPU losses (loss_parity.h): the code the CUDA executor launches, checked where there is no
// device. What only a device checks (the launches, the block sums, the copies) is losses_cuda_test.cc's.
#include "optim/loss_kernels.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "host_executor.h"
#include "loss_parity.h"
#include "test_main.h"

namespace satsplat::optim {
namespace {

using testing::ImageF;

float* GradData(const ImageF& like, ImageF* grad) {
  if (grad == nullptr) return nullptr;
  *grad = ImageF(like.channels, like.height, like.width);
  return grad->data.data();
}

testing::LossImplementation OnHost() {
  testing::LossImplementation impl;
  impl.image = [](const ImageF& p, const ImageF& t, const ImageF* m, double l, ImageF* g) {
    testing::HostExecutor e;
    return kernels::ImageLossOn(e, p.data.data(), t.data.data(), m ? m->data.data() : nullptr, p.channels,
                                p.height, p.width, l, GradData(p, g));
  };
  auto per_pixel = [](kernels::PerPixelLoss kind) {
    return [kind](const ImageF& v, const ImageF* m, ImageF* g) {
      testing::HostExecutor e;
      return kernels::PerPixelMeanOn(e, kind, v.data.data(), m ? m->data.data() : nullptr, v.channels, v.height,
                                     v.width, GradData(v, g));
    };
  };
  impl.shadow_entropy = per_pixel(kernels::PerPixelLoss::kShadowEntropy);
  impl.distortion = per_pixel(kernels::PerPixelLoss::kDistortion);
  impl.opacity_entropy = [](const Eigen::VectorXf& l, Eigen::VectorXf* g) {
    testing::HostExecutor e;
    if (g != nullptr) g->setZero(l.size());
    return kernels::OpacityEntropyOn(e, l.data(), std::size_t(l.size()), g ? g->data() : nullptr);
  };
  impl.pearson = [](const ImageF& r, const ImageF& mono, const ImageF* m, ImageF* g) {
    testing::HostExecutor e;
    return kernels::PearsonDepthOn(e, r.data.data(), mono.data.data(), m ? m->data.data() : nullptr, r.height,
                                   r.width, GradData(r, g));
  };
  impl.normal = [](const ImageF& b, const ImageF& a, const ImageF& alt, const splat::AffineCamera& c,
                   const ImageF* m, ImageF* gn, ImageF* ga, ImageF* galt) {
    testing::HostExecutor e;
    return kernels::NormalConsistencyOn(
        e, b.data.data(), a.data.data(), alt.data.data(), m ? m->data.data() : nullptr, alt.height, alt.width,
        NormalGeometryOf("test", c), GradData(b, gn), GradData(a, ga), GradData(alt, galt));
  };
  return impl;
}

// The same arithmetic as the CPU losses but for the order of the sums within a row and the CPU filters' fused
// multiply-adds (losses.cc's filters are also compiled for x86-64-v3): far inside the device's bound.
constexpr double kHostRelative = 1e-5;

TEST(LossKernels, TheImageLossAndItsGradientAreTheCpusOnTheHost) {
  testing::ExpectImageLossParity(OnHost(), satsplat::testing::TestSeed(), kHostRelative);
}

TEST(LossKernels, ThePerPixelMeansAndTheirGradientsAreTheCpusOnTheHost) {
  testing::ExpectPerPixelParity(OnHost(), satsplat::testing::TestSeed() + 1, kHostRelative);
}

TEST(LossKernels, TheOpacityEntropyAndItsGradientAreTheCpusOnTheHost) {
  testing::ExpectOpacityEntropyParity(OnHost(), satsplat::testing::TestSeed() + 2, kHostRelative);
}

TEST(LossKernels, TheNormalConsistencyAndItsGradientsAreTheCpusOnTheHost) {
  testing::ExpectNormalConsistencyParity(OnHost(), satsplat::testing::TestSeed() + 5, kHostRelative);
}

TEST(LossKernels, AConstantDepthMapAndAnEmptyMaskGiveTheCpusDefinedValuesOnTheHost) {
  testing::ExpectDegenerateParity(OnHost(), satsplat::testing::TestSeed() + 3);
}

// The check can fail: an SSIM whose backward skips G^T's row pass (a plausible kernel bug) is far off.
TEST(LossKernels, TheParityCheckSeesABackwardWithoutTheRowPass) {
  std::mt19937_64 rng(satsplat::testing::TestSeed() + 4);
  const ImageF pred = testing::RandomImage(1, 24, 31, 0, 1, rng),
               target = testing::RandomImage(1, 24, 31, 0, 1, rng);
  testing::HostExecutor e;
  ImageF g(1, 24, 31), g_cpu;
  const int plane = 24 * 31;
  const kernels::FilterView f = kernels::MakeFilter(e, 24, 31);
  float* planes = e.Planes(5 * plane);
  float* grads = e.Grads(3 * plane);
  double* v = e.Values(plane);
  e.Launch(plane, kernels::RowPass<5, true>{pred.data.data(), target.data.data(), 24, 31, f, planes});
  e.Launch(plane, kernels::SsimColumn{planes, 24, 31, f, nullptr, -1.0 / plane, v, grads});
  // The bug: the column pass straight on the per-pixel gradients.
  e.Launch(plane,
           kernels::SsimBackwardColumn{grads, pred.data.data(), target.data.data(), 24, 31, f, g.data.data()});
  SsimLoss(pred, target, nullptr, &g_cpu);
  double worst = 0, scale = 0;
  for (int i = 0; i < plane; ++i) {
    worst = std::max(worst, double(std::abs(g.data[i] - g_cpu.data[i])));
    scale = std::max(scale, double(std::abs(g_cpu.data[i])));
  }
  EXPECT_GT(worst, 100 * testing::kParityRelative * scale);
}

}  // namespace
}  // namespace satsplat::optim
