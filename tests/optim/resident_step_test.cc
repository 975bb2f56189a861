// The resident training step (resident_step.h) on the host executor (host_step_executor.h) against the CPU's
// Trainer::Step (resident_parity.h): the sequence the device runs, with its surfels, gradient and moments in the
// executor's buffers. The losses' kernels agree with the CPU's losses to rounding (their SSIM filters add in
// another order), so the runs agree to rounding, not to the bit.

#include "optim/resident_step.h"

#include <gtest/gtest.h>

#include <memory>

#include "optim/host_step_executor.h"
#include "optim/resident_parity.h"
#include "test_main.h"
#include "util/error.h"

namespace satsplat::optim {
namespace {

using testing::FastOptions;
using testing::HostStepExecutor;
using testing::Patch;
using testing::Views;

std::unique_ptr<ResidentStep> OnHost(const OptimiseOptions& o, double depth_unit_m) {
  return std::make_unique<ResidentStepOn<HostStepExecutor>>("host", o, depth_unit_m);
}

TEST(ResidentStep, TheFirstStepsAreTheCpus) { testing::ExpectTheFirstStepsAreTheCpus(OnHost, {}); }
TEST(ResidentStep, TheOtherBranchesAreTheCpus) { testing::ExpectTheOtherBranchesAreTheCpus(OnHost, {}); }
TEST(ResidentStep, ExtraViewsAreTheCpus) { testing::ExpectExtraViewsAreTheCpus(OnHost, {}); }
TEST(ResidentStep, ARunWithDensificationFollowsTheCpus) {
  testing::ExpectARunWithDensificationFollowsTheCpus(OnHost, {});
}

TEST(ResidentStep, RejectsAnotherDensificationStrategy) {
  SceneModel init;
  init.surfels = Patch(false, 2);
  const OptimiseOptions o = FastOptions();
  struct None final : DensifyStrategy {
    splat::DensifyStats* BeforeBackward(int) override { return nullptr; }
    void AfterBackward(const BackwardInfo&) override {}
    void StepEnd(int, const DensifyTarget&) override {}
    void Reset(int) override {}
  };
  Trainer t(Views(Patch(true, 1)), init, o, 6.0, 0.5, std::make_unique<None>());
  EXPECT_THROW(t.SetResidentStep(OnHost(o, 1.0)), Error);
}

}  // namespace
}  // namespace satsplat::optim
