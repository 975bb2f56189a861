// The trainer on the CUDA backend against the CPU (ctest label cuda; skipped without a device): one training
// step's parameters, and a short run's losses.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <utility>

#include "optim/patch_scene.h"
#include "optim/trainer.h"
#include "splat/rasterizer_cuda.h"
#include "test_main.h"

namespace satsplat::optim {
namespace {

using testing::FastOptions;
using testing::Patch;
using testing::Views;

// The fraction of entries of `a` that differ from `b`'s by more than `tol`.
template <typename M>
double FractionDiffering(const M& a, const M& b, double tol) {
  if (b.size() == 0) return 0;
  return double(((a - b).cwiseAbs().array() > typename M::Scalar(tol)).count()) / double(b.size());
}

// Two trainers from the same model and options, one on the CPU, one on device 0.
struct CpuAndDevice {
  Trainer cpu, gpu;
};
CpuAndDevice MakeTrainers(OptimiseOptions o) {
  SceneModel init;
  init.surfels = Patch(false, 2);
  Trainer cpu(Views(Patch(true, 1)), init, o, 6.0, 0.5);
  o.backend = &splat::CudaBackend(0);
  Trainer gpu(Views(Patch(true, 1)), init, o, 6.0, 0.5);
  return {std::move(cpu), std::move(gpu)};
}

// One step from the same state: Adam's first update is about lr x sign(g) per parameter, so a parameter whose
// gradient is near zero may move either way on either backend (float sums in another order); all others agree.
TEST(TrainerCuda, OneStepMovesTheParametersAsTheCpusDoes) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const OptimiseOptions o = FastOptions();
  auto [cpu, gpu] = MakeTrainers(o);
  const StepStats sc = cpu.Step(), sg = gpu.Step();
  EXPECT_NEAR(sg.loss_img, sc.loss_img, 1e-4 * std::max(1.0, sc.loss_img));
  EXPECT_NEAR(sg.loss_total, sc.loss_total, 1e-3 * std::max(1.0, sc.loss_total));
  const auto& a = gpu.model().surfels;
  const auto& b = cpu.model().surfels;
  ASSERT_EQ(a.size(), b.size());
  const double tol_means = 1e-3 * o.lr.means, tol_colors = 1e-3 * o.lr.colors, tol_op = 1e-3 * o.lr.opacities;
  EXPECT_LT(FractionDiffering(a.means_in_tile, b.means_in_tile, tol_means), 0.01);
  EXPECT_LT(FractionDiffering(a.features, b.features, tol_colors), 0.01);
  EXPECT_LT(FractionDiffering(a.opacity_logits, b.opacity_logits, tol_op), 0.01);
  EXPECT_LT((a.means_in_tile - b.means_in_tile).cwiseAbs().maxCoeff(), 2.5 * o.lr.means);
}

// A short run with densification: the losses follow the CPU's and the surfel count stays close.
TEST(TrainerCuda, AShortRunFollowsTheCpusLosses) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const OptimiseOptions o = FastOptions();
  auto [cpu, gpu] = MakeTrainers(o);
  double lc = 0, lg = 0;
  for (int it = 0; it < o.iterations; ++it) {
    const StepStats sc = cpu.Step(), sg = gpu.Step();
    if (it >= o.iterations - 10) {
      lc += sc.loss_img / 10;
      lg += sg.loss_img / 10;
    }
  }
  EXPECT_NEAR(lg, lc, 0.05 * lc);
  EXPECT_NEAR(double(gpu.model().surfels.size()), double(cpu.model().surfels.size()),
              0.05 * cpu.model().surfels.size());
}

}  // namespace
}  // namespace satsplat::optim
