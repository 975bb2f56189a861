#pragma once
// The checks of a resident training step (resident_step.h) against the CPU's Trainer::Step on the patch scene
// (patch_scene.h), shared by the host executor's run (resident_step_test.cc) and the device's
// (resident_step_cuda_test.cc): the first steps' losses and parameters with shadows, the geometry terms,
// L_refine's own step and the opacity entropy; the other branches (no shadows, L_refine joined, a warm-up, the
// albedo clamp); a run through densification with splits and clones, and the checkpoint it saves resumed on the
// CPU.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <utility>
#include <vector>

#include "optim/patch_scene.h"
#include "optim/resident_step.h"
#include "optim/trainer.h"

namespace satsplat::optim::testing {

template <typename M>
inline double FractionDiffering(const M& a, const M& b, double tol) {
  if (b.size() == 0) return 0;
  return double(((a - b).cwiseAbs().array() > typename M::Scalar(tol)).count()) / double(b.size());
}

// The implementation under test: a ResidentStep for the options and the trainer's depth unit.
using ResidentFactory = std::function<std::unique_ptr<ResidentStep>(const OptimiseOptions&, double)>;

// How close the resident run must follow the CPU's: the losses of one step (relative), and over a run the surfel
// count and the summed image loss (relative).
struct ResidentTolerance {
  double step_losses = 1e-6;
  double run_surfels = 0.01;
  double run_loss = 1e-3;
};

struct CpuAndResident {
  Trainer cpu, resident;
};
inline CpuAndResident MakeTrainers(const OptimiseOptions& o, const ResidentFactory& make) {
  SceneModel init;
  init.surfels = Patch(false, 2);
  Trainer cpu(Views(Patch(true, 1)), init, o, 6.0, 0.5);
  Trainer resident(Views(Patch(true, 1)), init, o, 6.0, 0.5);
  resident.SetResidentStep(make(o, resident.depth_unit_m()));
  return {std::move(cpu), std::move(resident)};
}

inline void ExpectSameStep(const StepStats& a, const StepStats& b, double tol) {
  EXPECT_EQ(a.view, b.view);
  EXPECT_NEAR(a.loss_img, b.loss_img, tol * std::max(1.0, b.loss_img));
  EXPECT_NEAR(a.loss_shadow, b.loss_shadow, tol * std::max(1.0, b.loss_shadow));
  EXPECT_NEAR(a.loss_norm, b.loss_norm, tol * std::max(1.0, b.loss_norm));
  EXPECT_NEAR(a.loss_dist, b.loss_dist, tol * std::max(1.0, b.loss_dist));
  EXPECT_NEAR(a.loss_ent, b.loss_ent, tol * std::max(1.0, b.loss_ent));
  EXPECT_NEAR(a.loss_refine, b.loss_refine, tol * std::max(1.0, b.loss_refine));
  EXPECT_NEAR(a.psnr, b.psnr, tol * b.psnr);
  EXPECT_EQ(a.surfels, b.surfels);
}

inline void ExpectSameSurfels(const splat::Surfels<float>& a, const splat::Surfels<float>& b,
                              const OptimiseOptions& o) {
  ASSERT_EQ(a.size(), b.size());
  // Adam's first updates are about lr x sign(g): a parameter whose gradient is near zero may move either way.
  EXPECT_LT(FractionDiffering(a.means_in_tile, b.means_in_tile, 1e-3 * o.lr.means), 0.01);
  EXPECT_LT(FractionDiffering(a.log_scales, b.log_scales, 1e-3 * o.lr.scales), 0.01);
  EXPECT_LT(FractionDiffering(a.opacity_logits, b.opacity_logits, 1e-3 * o.lr.opacities), 0.01);
  EXPECT_LT(FractionDiffering(a.features, b.features, 1e-3 * o.lr.colors), 0.01);
}

// The first steps, with shadows, the geometry terms, the depth-prior-free views, L_refine's own step and the
// opacity entropy: the same losses and parameters.
inline void ExpectTheFirstStepsAreTheCpus(const ResidentFactory& make, const ResidentTolerance& tol) {
  const OptimiseOptions o = FastOptions();
  auto [cpu, resident] = MakeTrainers(o, make);
  for (int it = 0; it < 3; ++it) {
    SCOPED_TRACE(it);
    ExpectSameStep(resident.Step(), cpu.Step(), tol.step_losses);
    ExpectSameSurfels(resident.model().surfels, cpu.model().surfels, o);
    for (std::size_t v = 0; v < cpu.model().radiometry.size(); ++v) {
      EXPECT_LT((resident.model().radiometry[v].ambient - cpu.model().radiometry[v].ambient).cwiseAbs().maxCoeff(),
                1e-3 * o.lr.ambient);
    }
  }
}

// Without shadows (the albedo under C, c), with L_refine joined to the main step, an appearance warm-up and an
// albedo rate that takes some albedo past [0, 1] (the clamp).
inline void ExpectTheOtherBranchesAreTheCpus(const ResidentFactory& make, const ResidentTolerance& tol) {
  OptimiseOptions o = FastOptions();
  o.shadows = false;
  o.lr.colors = 0.4;
  o.refine.own_step = false;
  o.appearance_warmup = 1;
  auto [cpu, resident] = MakeTrainers(o, make);
  for (int it = 0; it < 3; ++it) {
    SCOPED_TRACE(it);
    ExpectSameStep(resident.Step(), cpu.Step(), tol.step_losses);
    ExpectSameSurfels(resident.model().surfels, cpu.model().surfels, o);
  }
}

// A run through densification (every 10 iterations from 10 to 30, surfels above 0.3 m split, the others cloned):
// the surfels after the first densification, the surfel counts and the losses follow the CPU's, and the state the
// resident trainer saves resumes on the CPU as where it stands.
inline void ExpectARunWithDensificationFollowsTheCpus(const ResidentFactory& make, const ResidentTolerance& tol) {
  OptimiseOptions o = FastOptions();
  o.densification.split_scale_m = 0.3;
  auto [cpu, resident] = MakeTrainers(o, make);
  double lc = 0, lr = 0;
  for (int it = 0; it < 25; ++it) {
    const StepStats sc = cpu.Step(), sr = resident.Step();
    lc += sc.loss_img;
    lr += sr.loss_img;
    EXPECT_NEAR(double(sr.surfels), double(sc.surfels), tol.run_surfels * sc.surfels) << "iteration " << it;
    if (sc.iteration + 1 == o.densification.start) {
      SCOPED_TRACE("after the first densification");
      ASSERT_GT(sc.surfels, Patch(false, 2).size()) << "it must densify";
      ExpectSameSurfels(resident.model().surfels, cpu.model().surfels, o);
    }
  }
  EXPECT_GT(resident.model().surfels.size(), Patch(false, 2).size()) << "the run must densify";
  EXPECT_NEAR(lr, lc, tol.run_loss * lc);
  const TrainerState saved = resident.SaveState();
  SceneModel init;
  init.surfels = Patch(false, 2);
  Trainer resumed(Views(Patch(true, 1)), init, o, 6.0, 0.5);
  resumed.LoadState(saved);
  const auto& a = resumed.model().surfels;
  const auto& b = resident.model().surfels;
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.means_in_tile, b.means_in_tile);
  EXPECT_EQ(a.features, b.features);
  // Both go on alike: the resident trainer's next step is the resumed CPU trainer's.
  ExpectSameStep(resident.Step(), resumed.Step(), tol.step_losses);
}

// Extra views with fixed radiometry (the refine stage's pseudo views), replaced between two runs of steps: the
// resident step renders each step against the view the trainer holds now.
inline void ExpectExtraViewsAreTheCpus(const ResidentFactory& make, const ResidentTolerance& tol) {
  const OptimiseOptions o = FastOptions();
  auto [cpu, resident] = MakeTrainers(o, make);
  const std::vector<TrainingView> views = Views(Patch(true, 1));
  for (int round = 0; round < 2; ++round) {
    SCOPED_TRACE(round);
    FixedRadiometryView extra;
    extra.view = views[std::size_t(round)];
    extra.view.target = views[std::size_t(3 - round)].target;  // another image under the same camera
    extra.radiometry.ambient = Eigen::Vector3d::Constant(0.3 + 0.1 * round);
    cpu.SetExtraViews({extra}, 1.0);
    resident.SetExtraViews({extra}, 1.0);
    for (int it = 0; it < 5; ++it) ExpectSameStep(resident.Step(), cpu.Step(), tol.step_losses);
  }
}

}  // namespace satsplat::optim::testing
