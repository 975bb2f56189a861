#pragma once
// A shaded view's inputs for the shading tests (CPU and CUDA): the main and sun renders of a random scene with
// shadows, their albedo, altitude and sun altitude, the radiometry and its constants.
#include "splat/image_formation.h"
#include "splat/shading.h"
#include "splat/sun_camera.h"
#include "splat/test_scenes.h"
#include "test_main.h"

namespace satsplat::splat::testing {

struct ShadingCase {
  AffineCamera main, sun;
  SatelliteView<float> view;
  SunMapCoeffs map;
  ShadeConstants<float> k;
  Image<float> grad_rendered, grad_visibility;
  ShadeInputs<float> Inputs() const { return {&view.albedo, &view.altitude, &view.sun_altitude}; }
  ShadedView<float> Forward() const { return {&view.sun_pixel, &view.sun_altitude_at_pixel, &view.visibility}; }
};

inline ShadingCase MakeShadingCase(int width, int height) {
  ShadingCase c;
  c.main = TestCamera(width, height);
  c.sun = MakeSunCamera(c.main, SunDirectionInTile(120.0, 35.0), 8);
  c.sun.b += Eigen::Vector2d(0.37, 0.61);
  SceneOptions so;
  so.count = 300;
  so.channels = 3;
  so.z_max = 12.0;
  const Surfels<float> s = RandomScene(c.main, so, satsplat::testing::TestSeed()).Cast<float>();
  Radiometry r;
  r.gain << 0.9, 0.05, 0.02, 0.03, 1.1, -0.04, 0.01, 0.02, 0.95;
  r.bias << 0.02, -0.01, 0.03;
  r.ambient << 0.45, 0.5, 0.55;
  ImageFormationOptions o;
  c.view = RenderSatelliteView(s, c.main, c.sun, r, o);
  c.map = SunMapOf(c.main, c.view.sun_rendered, "test");
  c.k.rho = static_cast<float>(o.shadow_density);
  c.k.eps = static_cast<float>(o.shadow_bias_m);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) c.k.gain[3 * i + j] = static_cast<float>(r.gain(i, j));
    c.k.bias[i] = static_cast<float>(r.bias[i]);
    c.k.ambient[i] = static_cast<float>(r.ambient[i]);
  }
  c.grad_rendered = PatternImage(c.view.rendered, 7, 0.1f, -0.3f);
  c.grad_visibility = PatternImage(c.view.visibility, 5, 0.1f, -0.2f);
  return c;
}

}  // namespace satsplat::splat::testing
