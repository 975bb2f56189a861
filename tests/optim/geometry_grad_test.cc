// End-to-end gradient check of the trainer's geometric terms (optim/geometry_terms.h): normal consistency, the
// distortion along the ray (in NDC of the depth unit), and the Pearson depth term on the view depth from the
// altitude map, through the altitude normalisation and the renderer's backward, against central finite
// differences in double precision on a tiny random scene.
#include <gtest/gtest.h>

#include <random>

#include "optim/geometry_terms.h"
#include "splat/gradcheck.h"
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

}  // namespace
}  // namespace satsplat::optim
