// End-to-end gradient check of the trainer's geometric terms (optim/geometry_terms.h): normal consistency, the
// distortion along the ray (in NDC of the depth unit), and the Pearson depth term on the view depth from the
// altitude map, through the altitude normalisation and the renderer's backward, against central finite
// differences in double precision on a tiny random scene.
#include <gtest/gtest.h>

#include <random>

#include "optim/geometry_terms.h"
#include "splat/gradcheck.h"
#include "splat/image_formation.h"
#include "splat/sun_camera.h"
#include "splat/test_scenes.h"
#include "test_main.h"

namespace satsplat::optim {
namespace {

TEST(GeometryTermsGrad, MatchesFiniteDifferencesThroughTheRenderer) {
  splat::AffineCamera cam = splat::testing::TestCamera(20, 18);
  splat::testing::SceneOptions so;
  so.count = 24;
  so.log_scale_min = 0.4;
  so.log_scale_max = 1.3;
  so.logit_min = -0.5;
  so.logit_max = 2.0;
  so.z_max = 8.0;
  splat::Surfels<double> s = splat::testing::RandomScene(cam, so, satsplat::testing::TestSeed());
  std::mt19937_64 rng(satsplat::testing::TestSeed() + 5);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  splat::Image<double> mono(1, cam.height, cam.width), mask(1, cam.height, cam.width);
  for (int r = 0; r < cam.height; ++r)
    for (int c = 0; c < cam.width; ++c) {
      mono.at(0, r, c) = 3.0 + 0.2 * c - 0.1 * r + 0.5 * uni(rng);  // relative depth, any scale and offset
      mask.at(0, r, c) = uni(rng) < 0.85 ? 1.0 : 0.0;               // a tile mask with some pixels outside
    }
  const GeometryWeights weights{0.7, 0.3, 0.5};
  for (const bool normalise : {true, false}) {
    for (const bool ndc : {true, false}) {
      SCOPED_TRACE(std::string(normalise ? "altitude normalised by alpha" : "raw blended altitude") +
                   (ndc ? ", distortion in NDC" : ", distortion in m^2"));
      OptimiseOptions opt;
      opt.normalise_altitude = normalise;
      opt.distortion_ndc = ndc;
      constexpr double kDepthUnitM = 2.5;
      splat::Surfels<double> scratch(s.size(), s.channels());
      auto loss = [&]() {
        scratch.SetZero();
        return GeometryTerms<double>(s, cam, opt, kDepthUnitM, weights, &mono, &mask, &scratch, nullptr, nullptr);
      };
      splat::Surfels<double> g(s.size(), s.channels());
      g.SetZero();
      Eigen::Vector2d g_b = Eigen::Vector2d::Zero();
      GeometryLosses parts;
      const double l = GeometryTerms<double>(s, cam, opt, kDepthUnitM, weights, &mono, &mask, &g, &g_b, &parts);
      // Every term is there and the total is their weighted sum.
      ASSERT_GT(parts.norm, 0.0);
      ASSERT_GT(parts.dist, 0.0);
      ASSERT_GT(parts.depth, 0.0);
      EXPECT_NEAR(l, weights.norm * parts.norm + weights.dist * parts.dist + weights.depth * parts.depth, 1e-12);
      EXPECT_NEAR(loss(), l, 1e-15);
      splat::testing::ExpectSurfelGradsMatch("geometry", &s, g, loss, /*check_features=*/false);
      EXPECT_TRUE(g.features.isZero(0));
      Eigen::Vector2d b = cam.b;
      auto loss_b = [&]() {
        cam.b = b;
        return loss();
      };
      splat::testing::ExpectBlockMatches("b", &b, g_b, loss_b);
      cam.b = b;
    }
  }
}

// The trainer's fused path (one main render with the geometry outputs, GeometryTermsOnOutputs, one backward with
// their gradients) against its plain reference (the satellite view and GeometryTerms, each with its own render
// and backward): the same losses and the same gradients, for every receiver mode of the image formation.
TEST(GeometryTermsFused, OneMainRenderAndBackwardEqualTheTermsRenderedApart) {
  splat::AffineCamera cam = splat::testing::TestCamera(30, 26);
  splat::testing::SceneOptions so;
  so.count = 36;
  so.channels = 3;
  so.log_scale_min = 0.3;
  so.log_scale_max = 1.2;
  so.logit_min = -0.5;
  so.logit_max = 2.0;
  so.z_max = 10.0;
  const splat::Surfels<double> s = splat::testing::RandomScene(cam, so, satsplat::testing::TestSeed());
  const splat::AffineCamera sun = splat::MakeSunCamera(cam, splat::SunDirectionInTile(120.0, 40.0), 6);
  splat::Radiometry rad;
  rad.gain << 0.9, 0.05, 0.02, 0.03, 1.1, -0.04, 0.01, 0.02, 0.95;
  rad.bias << 0.02, -0.01, 0.03;
  std::mt19937_64 rng(satsplat::testing::TestSeed() + 9);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  splat::Image<double> mono(1, cam.height, cam.width), dR(3, cam.height, cam.width), dV(1, cam.height, cam.width);
  for (double& x : mono.data) x = 2.0 + uni(rng);
  for (double& x : dR.data) x = uni(rng) - 0.5;
  for (double& x : dV.data) x = uni(rng) - 0.5;
  const GeometryWeights weights{0.7, 0.3, 0.5};
  constexpr double kDepthUnitM = 2.5;
  for (const int mode : {0, 1, 2}) {
    SCOPED_TRACE(mode == 0 ? "normalised altitude" : mode == 1 ? "raw blended altitude" : "median receiver");
    OptimiseOptions opt;
    opt.normalise_altitude = mode != 1;
    opt.median_receiver = mode == 2;
    const splat::ImageFormationOptions fo_apart = ImageFormationOptionsOf(opt);

    // Apart: the reference.
    const auto v_apart = splat::RenderSatelliteView<double>(s, cam, sun, rad, fo_apart);
    splat::SatelliteViewGrads<double> g_apart;
    splat::RenderSatelliteViewBackward<double>(s, cam, sun, rad, fo_apart, v_apart, dR, dV, &g_apart);
    splat::Surfels<double> geo(s.size(), s.channels());
    geo.SetZero();
    Eigen::Vector2d geo_b = Eigen::Vector2d::Zero();
    GeometryLosses l_apart;
    const double total_apart =
        GeometryTerms<double>(s, cam, opt, kDepthUnitM, weights, &mono, nullptr, &geo, &geo_b, &l_apart);
    AddSurfels(geo, &g_apart.surfels);

    // Fused.
    splat::ImageFormationOptions fo = fo_apart;
    fo.geometry_outputs = true;
    const auto v = splat::RenderSatelliteView<double>(s, cam, sun, rad, fo);
    double image_diff = 0;
    for (std::size_t k = 0; k < v.rendered.data.size(); ++k)
      image_diff = std::max(image_diff, std::abs(v.rendered.data[k] - v_apart.rendered.data[k]));
    EXPECT_LT(image_diff, 1e-12) << "the geometry outputs change the image";
    splat::OutputGrads<double> og;
    GeometryLosses l_fused;
    const double total = GeometryTermsOnOutputs<double>(v.main_geometry, cam, opt, kDepthUnitM, weights, &mono,
                                                        nullptr, &og, &l_fused);
    splat::SatelliteViewGrads<double> g;
    splat::RenderSatelliteViewBackward<double>(s, cam, sun, rad, fo, v, dR, dV, &g, nullptr, &og);

    ASSERT_GT(l_apart.norm, 0.0);
    ASSERT_GT(l_apart.dist, 0.0);
    ASSERT_GT(l_apart.depth, 0.0);
    EXPECT_NEAR(total, total_apart, 1e-12 * std::abs(total_apart));
    EXPECT_NEAR(l_fused.norm, l_apart.norm, 1e-12);
    EXPECT_NEAR(l_fused.dist, l_apart.dist, 1e-12);
    EXPECT_NEAR(l_fused.depth, l_apart.depth, 1e-12);
    const double scale = g_apart.surfels.means_in_tile.cwiseAbs().maxCoeff();
    ASSERT_GT(scale, 0.0);
    EXPECT_LT((g.surfels.means_in_tile - g_apart.surfels.means_in_tile).cwiseAbs().maxCoeff(), 1e-9 * scale);
    EXPECT_LT((g.surfels.quats - g_apart.surfels.quats).cwiseAbs().maxCoeff(), 1e-9 * scale);
    EXPECT_LT((g.surfels.log_scales - g_apart.surfels.log_scales).cwiseAbs().maxCoeff(), 1e-9 * scale);
    EXPECT_LT((g.surfels.opacity_logits - g_apart.surfels.opacity_logits).cwiseAbs().maxCoeff(), 1e-9 * scale);
    EXPECT_LT((g.surfels.features - g_apart.surfels.features).cwiseAbs().maxCoeff(), 1e-9 * scale);
    EXPECT_LT((g.b_main - (g_apart.b_main + geo_b)).norm(), 1e-9 * scale);
    EXPECT_LT((g.b_sun - g_apart.b_sun).norm(), 1e-9 * scale);
  }
  // Output gradients without the outputs are refused.
  const auto v = splat::RenderSatelliteView<double>(s, cam, sun, rad, {});
  splat::OutputGrads<double> og;
  og.normal = splat::Image<double>(3, cam.height, cam.width);
  splat::SatelliteViewGrads<double> g;
  EXPECT_THROW(splat::RenderSatelliteViewBackward<double>(s, cam, sun, rad, {}, v, dR, dV, &g, nullptr, &og),
               std::invalid_argument);
}

}  // namespace
}  // namespace satsplat::optim
