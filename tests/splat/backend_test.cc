#include "splat/backend.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "splat/image_formation.h"
#include "splat/test_scenes.h"
#include "test_main.h"

namespace satsplat::splat {
namespace {

using testing::HardScene;
using testing::TestCamera;

RenderOptions Everything(const RasterBackend* backend) {
  RenderOptions o;
  o.features = o.depth = o.alpha = o.normal = o.distortion = o.median = true;
  o.backend = backend;
  return o;
}

OutputGrads<float> OnesLike(const RenderOutputs<float>& out) {
  OutputGrads<float> g = out;
  for (auto* img : {&g.features, &g.depth, &g.alpha, &g.normal, &g.distortion, &g.median})
    for (std::size_t k = 0; k < img->data.size(); ++k) img->data[k] = float(k % 7) / 7.0f - 0.4f;
  return g;
}

// Render and RenderBackwardAdd through RenderOptions::backend = CpuBackend() are the CPU functions, bit for bit.
TEST(Backend, TheCpuBackendIsTheCpuRasterizerBitForBit) {
  const AffineCamera cam = TestCamera(50, 34);
  const Surfels<float> s = HardScene(cam, satsplat::testing::TestSeed()).Cast<float>();
  RenderState<float> a, b;
  const RenderOutputs<float> direct = Render(s, cam, Everything(nullptr), &a);
  const RenderOutputs<float> via = Render(s, cam, Everything(&CpuBackend()), &b);
  EXPECT_EQ(direct.features.data, via.features.data);
  EXPECT_EQ(direct.median.data, via.median.data);
  EXPECT_EQ(direct.distortion.data, via.distortion.data);
  EXPECT_EQ(a.backend, nullptr);
  EXPECT_EQ(b.backend, &CpuBackend());
  const OutputGrads<float> og = OnesLike(direct);
  RenderGrads<float> ga, gb;
  RenderBackward(s, cam, Everything(nullptr), a, og, &ga);
  RenderBackward(s, cam, Everything(&CpuBackend()), b, og, &gb);
  EXPECT_TRUE(ga.surfels.means_in_tile == gb.surfels.means_in_tile);
  EXPECT_TRUE(ga.surfels.quats == gb.surfels.quats);
  EXPECT_TRUE(ga.surfels.features == gb.surfels.features);
  EXPECT_EQ(ga.b, gb.b);
}

TEST(Backend, AStateBelongsToTheBackendThatRenderedIt) {
  const AffineCamera cam = TestCamera(40, 30);
  const Surfels<float> s = HardScene(cam, satsplat::testing::TestSeed()).Cast<float>();
  RenderState<float> st;
  const RenderOutputs<float> out = Render(s, cam, Everything(nullptr), &st);
  RenderGrads<float> g;
  try {
    RenderBackward(s, cam, Everything(&CpuBackend()), st, OnesLike(out), &g);
    ADD_FAILURE() << "a backward on another backend's state";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("another backend"), std::string::npos) << e.what();
  }
  // A gradient to add to of the wrong size names both sizes, on the CPU functions and on a backend.
  for (const RasterBackend* b : {static_cast<const RasterBackend*>(nullptr), &CpuBackend()}) {
    RenderState<float> sb;
    (void)Render(s, cam, Everything(b), &sb);
    Surfels<float> wrong(s.size() + 1, s.channels());
    Eigen::Vector2d gb = Eigen::Vector2d::Zero();
    try {
      RenderBackwardAdd(s, cam, Everything(b), sb, OnesLike(out), &wrong, &gb);
      ADD_FAILURE() << "a gradient of the wrong size was taken";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("the gradient to add to has " + std::to_string(s.size() + 1) +
                                           " surfels of " + std::to_string(s.channels()) + " channels"),
                std::string::npos)
          << e.what();
    }
  }
  // A backend renders float surfels; double is the CPU reference's.
  const Surfels<double> d = HardScene(cam, satsplat::testing::TestSeed());
  EXPECT_THROW(Render(d, cam, Everything(&CpuBackend())), std::invalid_argument);
}

// The shadowed image formation sends both its renders to ImageFormationOptions::backend.
TEST(Backend, TheImageFormationRendersOnItsBackend) {
  const AffineCamera cam = TestCamera(40, 30);
  const Surfels<float> s = HardScene(cam, satsplat::testing::TestSeed()).Cast<float>();
  AffineCamera sun = TestCamera(60, 44);
  sun.W << 0.9, 0.1, -0.6, 0.0, -1.0, 0.4;
  ImageFormationOptions fo;
  const SatelliteView<float> a = RenderSatelliteView(s, cam, sun, Radiometry{}, fo);
  fo.backend = &CpuBackend();
  const SatelliteView<float> b = RenderSatelliteView(s, cam, sun, Radiometry{}, fo);
  EXPECT_EQ(a.rendered.data, b.rendered.data);
  EXPECT_EQ(b.main_state.backend, &CpuBackend());
  EXPECT_EQ(b.sun_state.backend, &CpuBackend());
  EXPECT_EQ(a.main_state.backend, nullptr);
}

// The memory plan grows linearly with the surfels, the entries and the pixels, and deterministic mode adds the
// per-entry records (one float per projected gradient and feature channel each).
TEST(Backend, RenderMemoryPlanScalesWithSurfelsEntriesAndPixels) {
  const auto fwd = [](int n, int c, int w, int h, double e, bool det) {
    return PlanRenderMemory(n, c, w, h, e, det).forward_bytes;
  };
  const auto bwd = [](int n, int c, int w, int h, double e, bool det) {
    return PlanRenderMemory(n, c, w, h, e, det).backward_bytes;
  };
  EXPECT_LT(PlanRenderMemory(0, 3, 0, 0, 4, true).Peak(), std::size_t(1) << 20);  // CUB's fixed scratch only
  const std::size_t f1 = fwd(1000, 3, 64, 64, 2, true), f2 = fwd(2000, 3, 64, 64, 2, true),
                    f3 = fwd(3000, 3, 64, 64, 2, true);
  EXPECT_GT(f2, f1);
  EXPECT_EQ(f3 - f2, f2 - f1);
  EXPECT_GT(fwd(1000, 3, 128, 128, 2, true), f1);
  EXPECT_GT(fwd(1000, 3, 64, 64, 4, true), f1);
  EXPECT_GT(fwd(1000, 8, 64, 64, 2, true), f1);
  const std::size_t records = 2000 * (std::size_t(kProjectedGradSize) + 3) * sizeof(float);
  EXPECT_GE(bwd(1000, 3, 64, 64, 2, true) - bwd(1000, 3, 64, 64, 2, false), records);
  EXPECT_EQ(fwd(1000, 3, 64, 64, 2, true), fwd(1000, 3, 64, 64, 2, false));
  // A DFC2019-sized tile (2.4 M surfels, 1,024^2 views, as the paper's): gigabytes, not megabytes or terabytes.
  const double gib =
      double(PlanRenderMemory(2400000, 3, 1024, 1024, kPlannedEntriesPerSurfel, true).Peak()) / double(1ull << 30);
  EXPECT_GT(gib, 0.5);
  EXPECT_LT(gib, 16.0);
}

}  // namespace
}  // namespace satsplat::splat
