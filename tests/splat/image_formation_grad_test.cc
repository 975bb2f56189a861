// Gradients of the full shadowed image formation against central finite differences in double precision.
#include <gtest/gtest.h>

#include <random>

#include "splat/gradcheck.h"
#include "splat/image_formation.h"
#include "splat/sun_camera.h"
#include "splat/test_scenes.h"
#include "test_main.h"

namespace satsplat::splat {
namespace {

// The full shadowed image formation against central finite differences in double precision: every surfel
// parameter, both camera translations, C, c and L_a.
TEST(ImageFormationGrad, MatchesFiniteDifferences) {
  AffineCamera main = testing::TestCamera(32, 28);
  testing::SceneOptions so;
  so.count = 40;
  so.channels = 3;
  so.log_scale_min = 0.2;
  so.log_scale_max = 1.1;
  so.logit_min = -0.5;
  so.logit_max = 2.0;
  so.z_max = 12.0;
  Surfels<double> s = testing::RandomScene(main, so, satsplat::testing::TestSeed());
  AffineCamera sun = MakeSunCamera(main, SunDirectionInTile(120.0, 40.0), 6);
  // Where A = 0 (no surfel) q falls exactly on the sun grid's integers, where the bilinear sample has a kink and
  // a central difference of b_sun is one-sided; a fractional grid offset keeps the loss smooth at the test point.
  sun.b += Eigen::Vector2d(0.37, 0.61);
  Radiometry radiometry;
  radiometry.gain << 0.9, 0.05, 0.02, 0.03, 1.1, -0.04, 0.01, 0.02, 0.95;
  radiometry.bias << 0.02, -0.01, 0.03;
  radiometry.ambient << 0.45, 0.5, 0.55;
  for (const int mode : {0, 1, 2, 3}) {
    SCOPED_TRACE(mode == 0   ? "altitudes normalised by alpha"
                 : mode == 1 ? "raw blended altitudes"
                 : mode == 2 ? "median receiver"
                             : "shadow bias 0.7 m");
    ImageFormationOptions opt;
    opt.normalise_altitude = mode != 1;
    opt.median_receiver = mode == 2;
    if (mode == 3) opt.shadow_bias_m = 0.7;

    std::mt19937_64 rng(satsplat::testing::TestSeed() + 17);
    std::uniform_real_distribution<double> uni(-1.0, 1.0);
    Image<double> w_r(3, main.height, main.width), w_v(1, main.height, main.width);
    for (double& x : w_r.data) x = uni(rng);
    for (double& x : w_v.data) x = uni(rng);
    auto loss = [&]() {
      const SatelliteView<double> v = RenderSatelliteView(s, main, sun, radiometry, opt);
      double l = 0.0;
      for (std::size_t k = 0; k < w_r.data.size(); ++k) l += w_r.data[k] * v.rendered.data[k];
      for (std::size_t k = 0; k < w_v.data.size(); ++k) l += w_v.data[k] * v.visibility.data[k];
      return l;
    };
    const SatelliteView<double> v = RenderSatelliteView(s, main, sun, radiometry, opt);
    int shadowed = 0;
    for (double x : v.visibility.data) shadowed += x < 0.9 ? 1 : 0;
    ASSERT_GT(shadowed, 20) << "the scene must cast shadows for this test to mean anything";
    SatelliteViewGrads<double> g;
    RenderSatelliteViewBackward(s, main, sun, radiometry, opt, v, w_r, w_v, &g);

    testing::ExpectSurfelGradsMatch("image", &s, g.surfels, loss);
    Eigen::Vector2d b_main = main.b, b_sun = sun.b;
    auto loss_b_main = [&]() {
      main.b = b_main;
      return loss();
    };
    testing::ExpectBlockMatches("b_main", &b_main, Eigen::Vector2d(g.b_main), loss_b_main);
    main.b = b_main;
    auto loss_b_sun = [&]() {
      sun.b = b_sun;
      return loss();
    };
    testing::ExpectBlockMatches("b_sun", &b_sun, Eigen::Vector2d(g.b_sun), loss_b_sun);
    sun.b = b_sun;
    testing::ExpectBlockMatches("gain", &radiometry.gain, Eigen::Matrix3d(g.gain), loss);
    testing::ExpectBlockMatches("bias", &radiometry.bias, Eigen::Vector3d(g.bias), loss);
    testing::ExpectBlockMatches("ambient", &radiometry.ambient, Eigen::Vector3d(g.ambient), loss);
  }
}

// RenderSatelliteViewBackwardAdd adds both renders' surfel gradients to the one it is given, exactly what
// RenderSatelliteViewBackward writes; the radiometry's and the cameras' gradients are the same.
TEST(ImageFormationBackwardAdd, AddsBothRendersGradientsToTheGivenOne) {
  const AffineCamera main = testing::TestCamera(32, 28);
  const Surfels<double> s =
      testing::RandomScene(main, testing::SmoothSceneOptions(80, 3), satsplat::testing::TestSeed());
  const AffineCamera sun = MakeSunCamera(main, SunDirectionInTile(120.0, 40.0), 6);
  Radiometry radiometry;
  radiometry.ambient << 0.45, 0.5, 0.55;
  ImageFormationOptions opt;
  opt.geometry_outputs = true;
  const SatelliteView<double> v = RenderSatelliteView(s, main, sun, radiometry, opt);
  const Image<double> dR = v.rendered, dV = v.visibility;
  OutputGrads<double> geometry = v.main_geometry;
  SatelliteViewGrads<double> written;
  RenderSatelliteViewBackward(s, main, sun, radiometry, opt, v, dR, dV, &written, nullptr, &geometry);
  SatelliteViewGrads<double> added;
  added.surfels =
      testing::RandomScene(main, testing::SmoothSceneOptions(80, 3), satsplat::testing::TestSeed() + 3);
  const Surfels<double> before = added.surfels;
  RenderSatelliteViewBackwardAdd(s, main, sun, radiometry, opt, v, dR, dV, &added, nullptr, &geometry);
  const auto expect_sum = [](const char* what, const auto& got, const auto& pre, const auto& add) {
    ASSERT_GT(add.cwiseAbs().maxCoeff(), 0.0) << what;
    EXPECT_LT((got - pre - add).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + add.cwiseAbs().maxCoeff())) << what;
  };
  expect_sum("means", added.surfels.means_in_tile, before.means_in_tile, written.surfels.means_in_tile);
  expect_sum("quats", added.surfels.quats, before.quats, written.surfels.quats);
  expect_sum("log_scales", added.surfels.log_scales, before.log_scales, written.surfels.log_scales);
  expect_sum("opacity_logits", added.surfels.opacity_logits, before.opacity_logits,
             written.surfels.opacity_logits);
  expect_sum("features", added.surfels.features, before.features, written.surfels.features);
  EXPECT_EQ(added.gain, written.gain);
  EXPECT_EQ(added.bias, written.bias);
  EXPECT_EQ(added.ambient, written.ambient);
  EXPECT_EQ(added.b_main, written.b_main);
  EXPECT_EQ(added.b_sun, written.b_sun);
  SatelliteViewGrads<double> unsized;
  EXPECT_THROW(
      RenderSatelliteViewBackwardAdd(s, main, sun, radiometry, opt, v, dR, dV, &unsized, nullptr, &geometry),
      std::invalid_argument);
}

}  // namespace
}  // namespace satsplat::splat
