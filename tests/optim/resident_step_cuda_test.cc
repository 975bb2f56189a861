// The resident training step on the CUDA device (resident_step_cuda.h) against the CPU's Trainer::Step
// (resident_parity.h; ctest label cuda, skipped without a device). The bounds are the device trainer's
// (trainer_cuda_test.cc): float sums in another order.

#include "optim/resident_step_cuda.h"

#include <gtest/gtest.h>

#include <memory>
#include <stdexcept>

#include "optim/resident_parity.h"
#include "splat/rasterizer_cuda.h"
#include "test_main.h"

namespace satsplat::optim {
namespace {

std::unique_ptr<ResidentStep> OnDevice(const OptimiseOptions& o, double depth_unit_m) {
  return MakeCudaResidentStep(0, o, depth_unit_m);
}

constexpr testing::ResidentTolerance kDevice{1e-4, 0.05, 0.05};

TEST(ResidentStepCuda, TheFirstStepsAreTheCpus) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectTheFirstStepsAreTheCpus(OnDevice, kDevice);
}
TEST(ResidentStepCuda, TheOtherBranchesAreTheCpus) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectTheOtherBranchesAreTheCpus(OnDevice, kDevice);
}
TEST(ResidentStepCuda, ExtraViewsAreTheCpus) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectExtraViewsAreTheCpus(OnDevice, kDevice);
}
TEST(ResidentStepCuda, ARunWithDensificationFollowsTheCpus) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectARunWithDensificationFollowsTheCpus(OnDevice, kDevice);
}

// Runs everywhere: without the device the factory says so.
TEST(ResidentStepCuda, NamesAMissingDevice) {
  EXPECT_THROW(MakeCudaResidentStep(splat::CudaDeviceCount(), OptimiseOptions{}, 1.0), std::runtime_error);
}

}  // namespace
}  // namespace satsplat::optim
