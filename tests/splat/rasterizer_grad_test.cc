// Gradients of the rasterizer (every parameter block and the camera translation b) against central finite
// differences in double precision, for each output and for all outputs at once.
#include <gtest/gtest.h>

#include <random>
#include <string>

#include "splat/gradcheck.h"
#include "splat/rasterizer.h"
#include "splat/test_scenes.h"
#include "test_main.h"

namespace satsplat::splat {
namespace {

using testing::ExpectBlockMatches;
using testing::ExpectSurfelGradsMatch;

enum Output { kFeatures, kDepth, kAlpha, kNormal, kDistortion, kMedian, kAll };
const char* OutputName(Output o) {
  switch (o) {
    case kFeatures:
      return "features";
    case kDepth:
      return "depth";
    case kAlpha:
      return "alpha";
    case kNormal:
      return "normal";
    case kDistortion:
      return "distortion";
    case kMedian:
      return "median";
    case kAll:
      return "all";
  }
  return "?";
}

Image<double> RandomImage(int c, int h, int w, std::mt19937_64* rng) {
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  Image<double> img(c, h, w);
  for (double& v : img.data) v = uni(*rng);
  return img;
}

double Dot(const Image<double>& a, const Image<double>& b) {
  if (a.empty() || b.empty()) return 0.0;
  double s = 0.0;
  for (std::size_t k = 0; k < a.data.size(); ++k) s += a.data[k] * b.data[k];
  return s;
}

struct Case {
  Output output;
  DepthMeasure measure;
};

class RasterizerGradTest : public ::testing::TestWithParam<Case> {};

TEST_P(RasterizerGradTest, MatchesFiniteDifferences) {
  const Case c = GetParam();
  // 40 x 32 (partial border tiles in x), 30 surfels of 1-3 px with moderate opacity: the blending never reaches
  // the early stop, so the loss is smooth at the sampled parameters.
  AffineCamera cam = testing::TestCamera(40, 32);
  testing::SceneOptions so = testing::SmoothSceneOptions(30, 2);
  so.z_max = 10.0;
  Surfels<double> s = testing::RandomScene(cam, so, satsplat::testing::TestSeed());

  RenderOptions opt;
  opt.features = opt.depth = opt.alpha = opt.normal = opt.distortion = opt.median = true;
  opt.depth_measure = c.measure;
  std::mt19937_64 rng(satsplat::testing::TestSeed() ^ 0x9e3779b97f4a7c15ull);
  OutputGrads<double> w;
  const bool all = c.output == kAll;
  if (all || c.output == kFeatures) w.features = RandomImage(2, cam.height, cam.width, &rng);
  if (all || c.output == kDepth) w.depth = RandomImage(1, cam.height, cam.width, &rng);
  if (all || c.output == kAlpha) w.alpha = RandomImage(1, cam.height, cam.width, &rng);
  if (all || c.output == kNormal) w.normal = RandomImage(3, cam.height, cam.width, &rng);
  if (all || c.output == kDistortion) w.distortion = RandomImage(1, cam.height, cam.width, &rng);
  if (all || c.output == kMedian) w.median = RandomImage(1, cam.height, cam.width, &rng);

  auto loss = [&]() {
    const RenderOutputs<double> out = Render(s, cam, opt);
    return Dot(out.features, w.features) + Dot(out.depth, w.depth) + Dot(out.alpha, w.alpha) +
           Dot(out.normal, w.normal) + Dot(out.distortion, w.distortion) + Dot(out.median, w.median);
  };
  RenderState<double> st;
  Render(s, cam, opt, &st);
  RenderGrads<double> g;
  RenderBackward(s, cam, opt, st, w, &g);

  const std::string name = OutputName(c.output);
  const bool features_matter = all || c.output == kFeatures;
  ExpectSurfelGradsMatch(name, &s, g.surfels, loss, features_matter, c.output != kMedian);
  Eigen::Vector2d b = cam.b;
  auto loss_b = [&]() {
    cam.b = b;
    return loss();
  };
  Eigen::Vector2d analytic_b = g.b;
  ExpectBlockMatches(name + " b", &b, analytic_b, loss_b);
  cam.b = b;
}

// The portable kernels' backward against finite differences too (the dispatched ones may be AVX2).
TEST(RasterizerGradBaseline, AllOutputsMatchFiniteDifferences) {
  AffineCamera cam = testing::TestCamera(36, 20);
  testing::SceneOptions so = testing::SmoothSceneOptions(20, 3);
  Surfels<double> s = testing::RandomScene(cam, so, satsplat::testing::TestSeed());
  RenderOptions opt;
  opt.features = opt.depth = opt.alpha = opt.normal = opt.distortion = opt.median = true;
  opt.kernels = RenderOptions::Kernels::kBaseline;
  std::mt19937_64 rng(satsplat::testing::TestSeed());
  OutputGrads<double> w;
  w.features = RandomImage(3, cam.height, cam.width, &rng);
  w.depth = RandomImage(1, cam.height, cam.width, &rng);
  w.alpha = RandomImage(1, cam.height, cam.width, &rng);
  w.normal = RandomImage(3, cam.height, cam.width, &rng);
  w.distortion = RandomImage(1, cam.height, cam.width, &rng);
  w.median = RandomImage(1, cam.height, cam.width, &rng);
  auto loss = [&]() {
    const RenderOutputs<double> out = Render(s, cam, opt);
    return Dot(out.features, w.features) + Dot(out.depth, w.depth) + Dot(out.alpha, w.alpha) +
           Dot(out.normal, w.normal) + Dot(out.distortion, w.distortion) + Dot(out.median, w.median);
  };
  RenderState<double> st;
  Render(s, cam, opt, &st);
  RenderGrads<double> g;
  RenderBackward(s, cam, opt, st, w, &g);
  ExpectSurfelGradsMatch("baseline", &s, g.surfels, loss);
}

// Output gradients that vanish on most pixels (whole tile rows, a whole tile, scattered pixels), without a
// feature term, as the sun view's gradient is: the backward then skips those pixels, rows and tiles and runs
// the kernels without feature channels. Against finite differences, with the dispatched and the portable
// kernels, on a render without features (the sun view's forward).
TEST(RasterizerGradSparse, ZeroPixelsAndNoFeatureTermMatchFiniteDifferences) {
  AffineCamera cam = testing::TestCamera(40, 36);
  testing::SceneOptions so = testing::SmoothSceneOptions(30, 3);
  Surfels<double> s = testing::RandomScene(cam, so, satsplat::testing::TestSeed());
  std::mt19937_64 rng(satsplat::testing::TestSeed() ^ 0x51ab5e);
  OutputGrads<double> w;
  w.depth = RandomImage(1, cam.height, cam.width, &rng);
  w.alpha = RandomImage(1, cam.height, cam.width, &rng);
  std::bernoulli_distribution keep(0.4);
  for (int row = 0; row < cam.height; ++row) {
    for (int col = 0; col < cam.width; ++col) {
      const bool zero_row = row % 5 == 2;                        // rows of no gradient inside tiles
      const bool zero_tile = row < 16 && col >= 16 && col < 32;  // one whole tile
      // Each term alone as well: pixels where only the depth or only the alpha term has a gradient.
      if (zero_row || zero_tile || !keep(rng)) w.depth.at(0, row, col) = 0.0;
      if (zero_row || zero_tile || !keep(rng)) w.alpha.at(0, row, col) = 0.0;
    }
  }
  for (const auto kernels : {RenderOptions::Kernels::kAuto, RenderOptions::Kernels::kBaseline}) {
    RenderOptions opt;
    opt.features = false;
    opt.depth = opt.alpha = true;
    opt.depth_measure = DepthMeasure::kAltitude;
    opt.kernels = kernels;
    auto loss = [&]() {
      const RenderOutputs<double> out = Render(s, cam, opt);
      return Dot(out.depth, w.depth) + Dot(out.alpha, w.alpha);
    };
    RenderState<double> st;
    Render(s, cam, opt, &st);
    RenderGrads<double> g;
    RenderBackward(s, cam, opt, st, w, &g);
    ExpectSurfelGradsMatch(kernels == RenderOptions::Kernels::kAuto ? "sparse" : "sparse baseline", &s, g.surfels,
                           loss, false);
    Eigen::Vector2d b = cam.b;
    auto loss_b = [&]() {
      cam.b = b;
      return loss();
    };
    Eigen::Vector2d analytic_b = g.b;
    ExpectBlockMatches("sparse b", &b, analytic_b, loss_b);
    cam.b = b;
  }
}

// A render without features gives the same depth and alpha as one with them, and a backward without a feature
// gradient the same surfel gradients as one with a zero feature gradient (the kernels without feature channels
// against the ones with them).
TEST(RasterizerNoFeatures, SameOutputsAndGradientsAsWithZeroFeatureTerms) {
  const AffineCamera cam = testing::TestCamera(48, 40);
  testing::SceneOptions so;
  so.count = 200;
  so.channels = 3;
  const Surfels<float> s = testing::RandomScene(cam, so, satsplat::testing::TestSeed()).Cast<float>();
  RenderOptions with, without;
  with.features = without.features = true;
  with.depth = with.alpha = without.depth = without.alpha = true;
  without.features = false;
  RenderState<float> st_with, st_without;
  const RenderOutputs<float> a = Render(s, cam, with, &st_with);
  const RenderOutputs<float> b = Render(s, cam, without, &st_without);
  EXPECT_TRUE(b.features.empty());
  EXPECT_EQ(a.depth.data, b.depth.data);
  EXPECT_EQ(a.alpha.data, b.alpha.data);
  OutputGrads<float> og;
  og.depth = a.depth;
  og.alpha = a.alpha;
  RenderGrads<float> g_without, g_with;
  RenderBackward(s, cam, without, st_without, og, &g_without);
  og.features = Image<float>(3, cam.height, cam.width, 0.0f);
  RenderBackward(s, cam, with, st_with, og, &g_with);
  EXPECT_EQ(g_with.surfels.means_in_tile, g_without.surfels.means_in_tile);
  EXPECT_EQ(g_with.surfels.quats, g_without.surfels.quats);
  EXPECT_EQ(g_with.surfels.log_scales, g_without.surfels.log_scales);
  EXPECT_EQ(g_with.surfels.opacity_logits, g_without.surfels.opacity_logits);
  EXPECT_TRUE(g_without.surfels.features.isZero(0));
  EXPECT_GT(g_without.surfels.means_in_tile.cwiseAbs().sum(), 0.0f);
}

// RenderBackwardAdd adds to the gradient it is given exactly what RenderBackward writes (and to dL/db), and
// refuses a gradient of another size.
TEST(RasterizerBackwardAdd, AddsToTheGivenGradientWhatRenderBackwardWrites) {
  const AffineCamera cam = testing::TestCamera(40, 36);
  const Surfels<double> s =
      testing::RandomScene(cam, testing::SmoothSceneOptions(120, 3), satsplat::testing::TestSeed());
  RenderOptions ro;
  ro.features = ro.depth = ro.alpha = ro.normal = ro.distortion = true;
  RenderState<double> st;
  const RenderOutputs<double> out = Render(s, cam, ro, &st);
  OutputGrads<double> og = out;  // any non-zero output gradients
  RenderGrads<double> written;
  RenderBackward(s, cam, ro, st, og, &written);
  ASSERT_GT(written.surfels.means_in_tile.cwiseAbs().sum(), 0.0);
  // A gradient already holding other terms, and a dL/db already holding some.
  Surfels<double> acc =
      testing::RandomScene(cam, testing::SmoothSceneOptions(120, 3), satsplat::testing::TestSeed() + 5);
  const Surfels<double> before = acc;
  Eigen::Vector2d b(0.25, -1.5);
  RenderBackwardAdd(s, cam, ro, st, og, &acc, &b);
  const auto expect_sum = [](const char* what, const auto& got, const auto& pre, const auto& add) {
    EXPECT_LT((got - pre - add).cwiseAbs().maxCoeff(), 1e-12 * (1.0 + add.cwiseAbs().maxCoeff())) << what;
  };
  expect_sum("means", acc.means_in_tile, before.means_in_tile, written.surfels.means_in_tile);
  expect_sum("quats", acc.quats, before.quats, written.surfels.quats);
  expect_sum("log_scales", acc.log_scales, before.log_scales, written.surfels.log_scales);
  expect_sum("opacity_logits", acc.opacity_logits, before.opacity_logits, written.surfels.opacity_logits);
  expect_sum("features", acc.features, before.features, written.surfels.features);
  EXPECT_NEAR(b.x(), 0.25 + written.b.x(), 1e-12 * (1.0 + std::abs(written.b.x())));
  EXPECT_NEAR(b.y(), -1.5 + written.b.y(), 1e-12 * (1.0 + std::abs(written.b.y())));
  Surfels<double> wrong(119, 3);
  wrong.SetZero();
  EXPECT_THROW(RenderBackwardAdd(s, cam, ro, st, og, &wrong, &b), std::invalid_argument);
  Surfels<double> wrong_channels(120, 4);
  wrong_channels.SetZero();
  EXPECT_THROW(RenderBackwardAdd(s, cam, ro, st, og, &wrong_channels, &b), std::invalid_argument);
  // An output gradient of the wrong size is refused naming the output and both shapes.
  OutputGrads<double> bad = og;
  bad.alpha = Image<double>(1, cam.height + 1, cam.width);
  try {
    RenderBackwardAdd(s, cam, ro, st, bad, &acc, &b);
    ADD_FAILURE() << "a gradient image of the wrong size passed";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("splat::RenderBackward: gradient image 'alpha' is 1x" +
                                         std::to_string(cam.height + 1)),
              std::string::npos)
        << e.what();
  }
}

INSTANTIATE_TEST_SUITE_P(
    Outputs, RasterizerGradTest,
    ::testing::Values(Case{kFeatures, DepthMeasure::kViewDepth}, Case{kDepth, DepthMeasure::kViewDepth},
                      Case{kDepth, DepthMeasure::kAltitude}, Case{kAlpha, DepthMeasure::kViewDepth},
                      Case{kNormal, DepthMeasure::kViewDepth}, Case{kDistortion, DepthMeasure::kViewDepth},
                      Case{kMedian, DepthMeasure::kViewDepth}, Case{kMedian, DepthMeasure::kAltitude},
                      Case{kAll, DepthMeasure::kViewDepth}),
    [](const ::testing::TestParamInfo<Case>& param_info) {
      return std::string(OutputName(param_info.param.output)) +
             (param_info.param.measure == DepthMeasure::kAltitude ? "_altitude" : "_depth");
    });

}  // namespace
}  // namespace satsplat::splat
