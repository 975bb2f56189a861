#include "refine/refine.h"

#include <gtest/gtest.h>

#include <set>

#include "../optim/tiny_scene.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::refine {
namespace {

using optim::tiny::TinyOptions;
using optim::tiny::TinySurfels;
using optim::tiny::TinyView;

optim::SceneModel TwoImageModel() {
  optim::SceneModel m;
  m.surfels = TinySurfels();
  m.radiometry.resize(2);
  m.radiometry[0].gain = Eigen::Matrix3d::Identity() * 0.8;
  m.radiometry[0].bias = Eigen::Vector3d(0.1, 0.0, 0.0);
  m.radiometry[1].gain = Eigen::Matrix3d::Identity() * 1.2;
  m.radiometry[1].bias = Eigen::Vector3d(-0.1, 0.2, 0.0);
  m.radiometry[1].ambient = Eigen::Vector3d::Constant(0.3);
  return m;
}

TEST(Refine, ReferenceColourSpaceIsTheMeanOrANamedImage) {
  const optim::SceneModel m = TwoImageModel();
  std::vector<optim::TrainingView> views(2);
  views[0].name = "a";
  views[1].name = "b";
  const splat::Radiometry mean = ReferenceRadiometry(m, views, kMeanColourReference);
  EXPECT_TRUE(mean.gain.isApprox(Eigen::Matrix3d::Identity()));
  EXPECT_TRUE(mean.bias.isApprox(Eigen::Vector3d(0.0, 0.1, 0.0)));
  EXPECT_TRUE(mean.ambient.isApprox(Eigen::Vector3d::Constant(0.4)));
  EXPECT_TRUE(ReferenceRadiometry(m, views, "b").gain.isApprox(m.radiometry[1].gain));
  EXPECT_THROW(ReferenceRadiometry(m, views, "c"), Error);
}

TEST(Refine, ModifiedGaussiansCarryTheColourCorrection) {
  const optim::SceneModel m = TwoImageModel();
  const splat::Surfels<float> s = ModifiedSurfels(m.surfels, m.radiometry[0]);
  EXPECT_FLOAT_EQ(s.features(0, 0), 0.8f * 0.5f + 0.1f);
  EXPECT_FLOAT_EQ(s.features(0, 1), 0.8f * 0.4f);
  EXPECT_EQ(s.means_in_tile, m.surfels.means_in_tile);  // geometry untouched
}

TEST(Refine, ThePseudoInputIsTheShadowCastRenderOfTheModifiedGaussiansWithItsCoverage) {
  const optim::SceneModel m = TwoImageModel();
  PseudoViewSpec v;
  v.camera = TinyView().camera;
  v.sun_dir_in_tile = Eigen::Vector3d(0.3, 0.2, 0.9).normalized();
  optim::OptimiseOptions o = TinyOptions();
  const io::Image in = RenderPseudoInput(m.surfels, m.radiometry[0], v, o);
  ASSERT_EQ(in.bands, 4);
  ASSERT_EQ(in.width, 24);
  // A flat grid casts no shadow on itself: the centre pixel blends C a + c of the reference over its coverage
  // (the modified Gaussians carry c, so it is weighted by alpha), times V = 1.
  const double alpha = in.at(3, 12, 12);
  EXPECT_GT(alpha, 0.85);
  EXPECT_NEAR(in.at(0, 12, 12), (0.8 * 0.5 + 0.1) * alpha, 1e-3);
  EXPECT_NEAR(in.at(2, 12, 12), 0.8 * 0.3 * alpha, 1e-3);
  // The corner lies beyond the 6 m grid (24 px at 2 px/m cover 12 m): a hole.
  EXPECT_LT(in.at(3, 0, 0), 0.5f);

  // As a training view: the refined image as target, the covered pixels as mask, the reference held.
  io::Image refined(24, 24, 3, 0.25f);
  v.index = 4;
  const optim::FixedRadiometryView t = PseudoTrainingView(v, in, refined, m.radiometry[0]);
  EXPECT_EQ(t.view.target.at(1, 5, 5), 0.25f);
  EXPECT_EQ(t.view.mask.at(0, 12, 12), 1.0f);
  EXPECT_EQ(t.view.mask.at(0, 0, 0), 0.0f);
  EXPECT_TRUE(t.radiometry.gain.isApprox(m.radiometry[0].gain));
  EXPECT_THROW(PseudoTrainingView(v, in, io::Image(20, 24, 3), m.radiometry[0]), Error);
}

TEST(Refine, CycleOptionsFollowThePapersRefineSchedule) {
  optim::OptimiseOptions geometric;
  RefineOptions r;
  const optim::OptimiseOptions o = CycleOptions(geometric, r);
  EXPECT_EQ(o.iterations, kPaperIterationsPerCycle);
  EXPECT_FALSE(o.depth_prior);
  EXPECT_EQ(o.weights.shadow, 0.0);
  EXPECT_NEAR(o.lr.means, 0.4 * geometric.lr.means, 1e-15);
  EXPECT_EQ(o.densification.start, 2000);
  EXPECT_EQ(o.densification.every, 2000);
  EXPECT_EQ(o.densification.stop, kPaperIterationsPerCycle);
  EXPECT_FALSE(o.multiscale);
  EXPECT_EQ(o.weights.img, geometric.weights.img);  // the rest as the geometric stage
  EXPECT_NO_THROW(o.Check());
  EXPECT_EQ(r.cycles, 5);
  EXPECT_EQ(r.pseudo_views, 180);
  EXPECT_EQ(r.sampler.image_size, 1024);
}

TEST(Refine, OptionsCheckNamesTheirKeys) {
  RefineOptions r;
  r.sampler.zoom_max = 1.0;
  try {
    r.Check();
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "zoom_max");
  }
  r = RefineOptions{};
  r.densify_every = 0;
  try {
    r.Check();
    FAIL();
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "densification.every");
  }
}

TEST(Refine, ExtraViewsJoinTheEpochsWithTheirOwnCameraAndFixedRadiometry) {
  optim::OptimiseOptions o = TinyOptions();
  o.iterations = 12;
  o.densify = false;
  optim::TrainingView original = TinyView();
  optim::Trainer t({original}, optim::SceneModel{TinySurfels(), {}, {}}, o, 3.0, 0.5);
  optim::FixedRadiometryView extra;
  extra.view = TinyView();
  extra.view.name = "pseudo";
  extra.view.camera.b += Eigen::Vector2d(1, 0);
  extra.radiometry.gain *= 0.5;
  t.SetExtraViews({extra, extra, extra}, 2.0);  // per epoch: 3 pseudo views and the original twice
  std::multiset<int> seen;
  for (int i = 0; i < 10; ++i) seen.insert(t.Step().view);
  EXPECT_EQ(seen.count(0), 4u);                                  // two epochs of 5
  EXPECT_EQ(seen.count(1) + seen.count(2) + seen.count(3), 6u);  // the extra views, indices 1..3
  // Only the original's radiometry is optimised; the extra views' stays as given.
  EXPECT_FALSE(t.model().radiometry[0].gain.isApprox(Eigen::Matrix3d::Identity(), 1e-12));
  EXPECT_EQ(t.extra_views()[0].radiometry.gain, Eigen::Matrix3d::Identity() * 0.5);
  // A checkpoint resumes with the same extra views.
  const optim::TrainerState state = t.SaveState();
  optim::Trainer u({original}, optim::SceneModel{TinySurfels(), {}, {}}, o, 3.0, 0.5);
  u.SetExtraViews({extra, extra, extra}, 2.0);
  u.LoadState(state);
  EXPECT_EQ(u.Step().view, t.Step().view);
}

}  // namespace
}  // namespace satsplat::refine
