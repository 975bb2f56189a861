// The satellite image formation on the CUDA device (CudaSatelliteView: image_formation_kernels.h's sequence on the
// CUDA executor, every image in device memory) against the CPU's, over image_formation_parity.h's cases. Skips
// where no CUDA device can be used; the host run of the same sequence is image_formation_kernels_test.cc.
#include "splat/image_formation_cuda.h"

#include <gtest/gtest.h>

#include <stdexcept>

#include "splat/image_formation_parity.h"
#include "splat/rasterizer_cuda.h"
#include "test_main.h"

namespace satsplat::splat {
namespace {

// The issue's float bound on the images and the surfels' gradients; the view's sums add every pixel's terms in
// the device's order (they cancel: RenderSatelliteView's own crop test allows them 1e-3).
constexpr double kImage = 1e-4;
constexpr double kSums = 1e-3;

testing::SatelliteRun DeviceRun(const testing::SatelliteCase& c) {
  CudaSatelliteView device(0);
  testing::SatelliteRun r;
  r.view = device.Render(c.surfels, c.main, c.sun, c.radiometry, c.options);
  r.grads.surfels = c.grad_start;
  r.stats = c.stats_start;
  device.BackwardAdd(c.surfels, c.radiometry, c.options, c.grad_rendered, c.grad_visibility, &r.grads, &r.stats,
                     c.with_geometry_grads ? &c.geometry_grads : nullptr);
  return r;
}

TEST(ImageFormationCuda, MatchesTheCpuImageFormation) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  testing::ExpectSatelliteParity(DeviceRun, satsplat::testing::TestSeed(), kImage, kSums);
}

// One object across views of different sizes keeps working (its buffers grow, the states are reused).
TEST(ImageFormationCuda, ReusesItsBuffersAcrossViews) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const std::vector<testing::SatelliteCase> cases = testing::SatelliteCases(satsplat::testing::TestSeed());
  CudaSatelliteView device(0);
  for (const int k : {1, 0, 1}) {  // 56 px wide, then 48, then 56 again
    const testing::SatelliteCase& c = cases[std::size_t(k)];
    const SatelliteView<float> a = device.Render(c.surfels, c.main, c.sun, c.radiometry, c.options);
    const SatelliteView<float> b = RenderSatelliteView<float>(c.surfels, c.main, c.sun, c.radiometry, c.options);
    testing::ExpectNearImage("R", a.rendered, b.rendered, kImage);
  }
}

TEST(ImageFormationCuda, RejectsABackwardOfOtherSurfels) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const testing::SatelliteCase c = testing::SatelliteCases(satsplat::testing::TestSeed())[0];
  CudaSatelliteView device(0);
  device.Render(c.surfels, c.main, c.sun, c.radiometry, c.options);
  Surfels<float> fewer = c.surfels;
  fewer.Resize(c.surfels.size() - 1, c.surfels.channels());
  SatelliteViewGrads<float> g;
  g.surfels = Surfels<float>(fewer.size(), fewer.channels());
  g.surfels.SetZero();
  EXPECT_THROW(device.BackwardAdd(fewer, c.radiometry, c.options, c.grad_rendered, c.grad_visibility, &g),
               std::invalid_argument);
}

// Runs everywhere: without a device the constructor says so.
TEST(ImageFormationCuda, NamesAMissingDevice) {
  const int missing = CudaDeviceCount();
  EXPECT_THROW(CudaSatelliteView{missing}, std::runtime_error);
}

}  // namespace
}  // namespace satsplat::splat
