// The image formation's per-pixel pass on the CUDA device against the CPU's (ShadeCuda / ShadeBackwardCuda
// against ShadeCpu / ShadeBackwardCpu): every output, the gradients on the albedo, A and S, the view's sums, in
// deterministic and atomic mode. Each test skips where no CUDA device can be used.
#include "splat/shading_cuda.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "shading_scene.h"
#include "splat/rasterizer_cuda.h"

namespace satsplat::splat {
namespace {

// Relative tolerance (float; the device's expf may differ from glibc's by an ulp or two).
constexpr double kTol = 1e-4;

double RelMax(const Image<float>& a, const Image<float>& b) {
  double e = 0, scale = 0;
  for (std::size_t i = 0; i < b.data.size(); ++i) {
    e = std::max(e, std::abs(double(a.data[i]) - double(b.data[i])));
    scale = std::max(scale, std::abs(double(b.data[i])));
  }
  return scale > 0 ? e / scale : e;
}

TEST(ShadingCuda, ForwardMatchesCpu) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const testing::ShadingCase c = testing::MakeShadingCase(70, 52);
  const Shaded<float> cpu = ShadeCpu(c.map, c.k, c.Inputs());
  const Shaded<float> gpu = ShadeCuda(0, c.map, c.k, c.Inputs());
  EXPECT_LT(RelMax(gpu.sun_pixel, cpu.sun_pixel), kTol);
  EXPECT_LT(RelMax(gpu.sun_altitude_at_pixel, cpu.sun_altitude_at_pixel), kTol);
  EXPECT_LT(RelMax(gpu.visibility, cpu.visibility), kTol);
  EXPECT_LT(RelMax(gpu.rendered, cpu.rendered), kTol);
}

TEST(ShadingCuda, BackwardMatchesCpuInBothModes) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const testing::ShadingCase c = testing::MakeShadingCase(70, 52);
  int shadowed = 0;
  for (float v : c.view.visibility.data) shadowed += v < 0.99f ? 1 : 0;
  ASSERT_GT(shadowed, 20) << "the case must cast shadows";
  const Image<float> no_grad_visibility;
  for (const int variant : {0, 1, 2}) {
    // 0: both modes below; 1: no dL/dV; 2: no gradient on the receiver's A.
    const Image<float>& gv = variant == 1 ? no_grad_visibility : c.grad_visibility;
    const bool receiver = variant != 2;
    const ShadeGrads<float> cpu =
        ShadeBackwardCpu(c.map, c.k, c.Inputs(), c.Forward(), c.grad_rendered, gv, receiver, 4);
    for (const bool deterministic : {true, false}) {
      SCOPED_TRACE(std::string(deterministic ? "deterministic" : "atomic") + ", variant " +
                   std::to_string(variant));
      const ShadeGrads<float> gpu = ShadeBackwardCuda(0, c.map, c.k, c.Inputs(), c.Forward(), c.grad_rendered, gv,
                                                      receiver, deterministic, 4);
      // The backward reads the forward's V and D_sun (no exp on the device), and the device rounds as the CPU
      // (no fused multiply-adds): in deterministic mode dL/dS is the CPU's to the bit.
      if (deterministic) {
        EXPECT_EQ(gpu.sun_altitude.data, cpu.sun_altitude.data);
      }
      ASSERT_EQ(gpu.albedo.channels, 4);
      EXPECT_LT(RelMax(gpu.albedo, cpu.albedo), kTol);
      EXPECT_LT(RelMax(gpu.altitude, cpu.altitude), kTol);
      EXPECT_LT(RelMax(gpu.sun_altitude, cpu.sun_altitude), kTol);
      const double scale = std::max(
          {1.0, cpu.gain.cwiseAbs().maxCoeff(), cpu.ambient.cwiseAbs().maxCoeff(), cpu.q.cwiseAbs().maxCoeff()});
      EXPECT_LT((gpu.gain - cpu.gain).cwiseAbs().maxCoeff(), kTol * scale);
      EXPECT_LT((gpu.bias - cpu.bias).cwiseAbs().maxCoeff(), kTol * scale);
      EXPECT_LT((gpu.ambient - cpu.ambient).cwiseAbs().maxCoeff(), kTol * scale);
      EXPECT_LT((gpu.q - cpu.q).cwiseAbs().maxCoeff(), kTol * scale);
    }
  }
  // Deterministic mode: the same bits on every run.
  const ShadeGrads<float> a =
      ShadeBackwardCuda(0, c.map, c.k, c.Inputs(), c.Forward(), c.grad_rendered, c.grad_visibility, true, true);
  const ShadeGrads<float> b =
      ShadeBackwardCuda(0, c.map, c.k, c.Inputs(), c.Forward(), c.grad_rendered, c.grad_visibility, true, true);
  EXPECT_EQ(a.sun_altitude.data, b.sun_altitude.data);
  EXPECT_EQ(a.gain, b.gain);
}

}  // namespace
}  // namespace satsplat::splat
