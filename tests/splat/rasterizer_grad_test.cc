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
  testing::SceneOptions so;
  so.count = 30;
  so.channels = 2;
  so.log_scale_min = 0.0;
  so.log_scale_max = 1.0;
  so.logit_min = -1.0;
  so.logit_max = 1.5;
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
  testing::SceneOptions so;
  so.count = 20;
  so.channels = 3;
  so.log_scale_min = 0.0;
  so.log_scale_max = 1.0;
  so.logit_min = -1.0;
  so.logit_max = 1.5;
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
