// The image formation's per-pixel pass (splat/shading.h) on the CPU: it is what RenderSatelliteView shades with
// (the image formation's tests and gradcheck cover its values and gradients), its shadows reach the sun view's
// gradient, and inconsistent inputs are errors naming the image.
#include "splat/shading.h"

#include <gtest/gtest.h>

#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>

#include "shading_scene.h"
#include "test_util.h"

namespace satsplat::splat {
namespace {

template <typename Fn>
std::string ArgumentErrorOf(Fn&& fn) {
  return satsplat::testing::MessageOf<std::invalid_argument>(std::forward<Fn>(fn), "(no std::invalid_argument)");
}

TEST(Shading, IsWhatTheImageFormationShadesWith) {
  const testing::ShadingCase c = testing::MakeShadingCase(48, 40);
  const Shaded<float> s = ShadeCpu(c.map, c.k, c.Inputs());
  EXPECT_EQ(s.rendered.data, c.view.rendered.data);
  EXPECT_EQ(s.visibility.data, c.view.visibility.data);
  EXPECT_EQ(s.sun_pixel.data, c.view.sun_pixel.data);
  EXPECT_EQ(s.sun_altitude_at_pixel.data, c.view.sun_altitude_at_pixel.data);
}

TEST(Shading, TheBackwardReachesTheSunViewWhereThePixelsAreShadowed) {
  testing::ShadingCase c = testing::MakeShadingCase(48, 40);
  int shadowed = 0;
  for (float v : c.view.visibility.data) shadowed += v < 0.99f ? 1 : 0;
  ASSERT_GT(shadowed, 20) << "the case must cast shadows";
  const ShadeGrads<float> g = ShadeBackwardCpu(c.map, c.k, c.Inputs(), c.Forward(), c.grad_rendered,
                                               c.grad_visibility, /*receiver_gradient=*/true, 5);
  EXPECT_EQ(g.albedo.channels, 5);
  EXPECT_EQ(g.sun_altitude.width, c.view.sun_rendered.width);
  int reached = 0;
  for (float x : g.sun_altitude.data) reached += x != 0.0f ? 1 : 0;
  EXPECT_GT(reached, 10);
  // Without the receiver's gradient A gets none, and the sun view the same.
  const ShadeGrads<float> nr = ShadeBackwardCpu(c.map, c.k, c.Inputs(), c.Forward(), c.grad_rendered,
                                                c.grad_visibility, /*receiver_gradient=*/false);
  EXPECT_EQ(std::accumulate(nr.altitude.data.begin(), nr.altitude.data.end(), 0.0), 0.0);
  EXPECT_EQ(nr.sun_altitude.data, g.sun_altitude.data);
}

TEST(Shading, InconsistentInputsAreErrorsNamingTheImage) {
  const testing::ShadingCase c = testing::MakeShadingCase(24, 20);
  ShadeInputs<float> in = c.Inputs();
  const Image<float> small(3, 10, 10);
  in.albedo = &small;
  EXPECT_NE(ArgumentErrorOf([&] { ShadeCpu(c.map, c.k, in); }).find("the albedo must be 3x20x24"),
            std::string::npos);
  in = c.Inputs();
  in.sun_altitude = nullptr;
  EXPECT_NE(ArgumentErrorOf([&] { ShadeCpu(c.map, c.k, in); }).find("needs the albedo"), std::string::npos);
  const Image<float> wrong(3, 20, 23);
  EXPECT_NE(ArgumentErrorOf([&] {
              ShadeBackwardCpu(c.map, c.k, c.Inputs(), c.Forward(), wrong, c.grad_visibility, true);
            }).find("grad_rendered must be 3x20x24"),
            std::string::npos);
  ShadedView<float> f = c.Forward();
  f.visibility = &small;
  EXPECT_NE(ArgumentErrorOf([&] {
              ShadeBackwardCpu(c.map, c.k, c.Inputs(), f, c.grad_rendered, c.grad_visibility, true);
            }).find("q, D_sun and V"),
            std::string::npos);
  AffineCamera flat = c.main;
  flat.W.setZero();
  EXPECT_NE(ArgumentErrorOf([&] { SunMapOf(flat, c.sun, "here"); }).find("here: the main camera"),
            std::string::npos);
}

}  // namespace
}  // namespace satsplat::splat
