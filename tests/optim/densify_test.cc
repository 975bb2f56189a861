#include "optim/densify.h"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include "optim/model.h"
#include "optim/trainer.h"
#include "test_main.h"
#include "tiny_scene.h"
#include "util/rng.h"

namespace satsplat::optim {
namespace {

using Surf = splat::Surfels<float>;

// Flat, upward-facing surfels of isotropic scale `scale_m` along x, opacity logit 2 (alpha 0.88).
Surf Row(int count, double scale_m) {
  Surf s(count, 3);
  for (int i = 0; i < count; ++i) {
    s.means_in_tile.row(i) << float(i), 0.5f * float(i), 1.0f;
    s.quats.row(i) << 1, 0, 0, 0;
    s.log_scales.row(i).setConstant(float(std::log(scale_m)));
    s.opacity_logits(i) = 2.0f;
    s.features.row(i) << 0.1f * float(i), 0.2f, 0.3f;
  }
  return s;
}

// Moments for `count` rows of `width`, element e of row r holding 100 r + e (m) and -(100 r + e) (v).
AdamGroup Moments(int count, int width) {
  AdamGroup g;
  g.learning_rate = 0.1;
  g.step = 5;
  for (int r = 0; r < count; ++r)
    for (int e = 0; e < width; ++e) {
      g.m.push_back(100.0 * r + e);
      g.v.push_back(-(100.0 * r + e));
    }
  return g;
}

DensifyOptions Options() {
  DensifyOptions d;
  d.every = 10;
  d.start = 10;
  d.stop = 100;
  d.grad_threshold = 2e-4;
  d.reference_image_px = 800;
  d.split_scale_m = 1.0;
  d.max_growth = 4.0;
  d.prune_opacity = 5e-3;
  return d;
}

// One view's statistics as a backward pass would leave them: raw pixel gradients `grad_px`, every surfel seen.
// loss_pixels = 2 x reference_image_px makes ReferenceNdcGrad equal to the raw gradient.
void Observe(GradientDensify* d, const std::vector<double>& grad_px, const DensifyOptions& o) {
  splat::DensifyStats* raw = d->BeforeBackward(int(grad_px.size()));
  ASSERT_NE(raw, nullptr);
  for (std::size_t i = 0; i < grad_px.size(); ++i) {
    raw->grad2d_norm_sum[i] = grad_px[i];
    raw->visible_count[i] = 1;
  }
  d->AfterBackward({0, 2 * o.reference_image_px});
}

// Surfel 0 transparent, 1 small with a large gradient, 2 large with a large gradient, 3 with a small gradient.
struct Scene {
  Surf surfels;
  AdamGroup means = Moments(4, 3), opacities = Moments(4, 1), features;  // features: never updated, no moments
  Rng rng{3};
  Scene() {
    surfels = Row(4, 0.2);
    surfels.opacity_logits(0) = -8.0f;                            // alpha 3.4e-4 < prune_opacity
    surfels.log_scales.row(2).setConstant(float(std::log(2.0)));  // larger than split_scale_m
  }
  DensifyTarget Target() {
    return DensifyTarget{&surfels, {{&means, 3}, {&opacities, 1}, {&features, 3}}, 4, &rng};
  }
};

float PairLogitOf(float logit) { return float(Logit(SplitOpacity(Sigmoid(logit)))); }

TEST(GradientDensify, PrunesClonesAndSplitsWithTheirMoments) {
  const DensifyOptions o = Options();
  GradientDensify d(o);
  Scene sc;
  const Surf before = sc.surfels;
  Observe(&d, {1e-3, 1e-3, 1e-3, 1e-5}, o);
  d.StepEnd(9, sc.Target());  // not a multiple of `every`: nothing happens
  ASSERT_EQ(sc.surfels.size(), 4);
  EXPECT_EQ(d.stats().visible_count[1], 1);
  d.StepEnd(10, sc.Target());

  // Kept surfels in their order (1, 3), then the clone of 1, then the two children of 2; 0 is gone.
  const Surf& s = sc.surfels;
  ASSERT_EQ(s.size(), 5);
  for (int row : {0, 2}) {
    EXPECT_TRUE(s.means_in_tile.row(row) == before.means_in_tile.row(1)) << row;
    EXPECT_TRUE(s.log_scales.row(row) == before.log_scales.row(1)) << row;
    EXPECT_TRUE(s.features.row(row) == before.features.row(1)) << row;
    EXPECT_FLOAT_EQ(s.opacity_logits(row), PairLogitOf(before.opacity_logits(1))) << row;
  }
  EXPECT_TRUE(s.means_in_tile.row(1) == before.means_in_tile.row(3));
  EXPECT_EQ(s.opacity_logits(1), before.opacity_logits(3));
  for (int row : {3, 4}) {
    const Eigen::Vector3f offset = (s.means_in_tile.row(row) - before.means_in_tile.row(2)).transpose();
    EXPECT_GT(offset.norm(), 0.0f) << row;
    EXPECT_EQ(offset.z(), 0.0f) << row;  // in the surfel's (horizontal) tangent plane
    EXPECT_NEAR(s.log_scales(row, 0), before.log_scales(2, 0) - std::log(o.split_scale_divisor), 1e-6) << row;
    EXPECT_FLOAT_EQ(s.opacity_logits(row), PairLogitOf(before.opacity_logits(2))) << row;
    EXPECT_TRUE(s.features.row(row) == before.features.row(2)) << row;
  }
  EXPECT_FALSE(s.means_in_tile.row(3) == s.means_in_tile.row(4));

  // Moments: those of the kept rows in their order, zeros for the new ones; the step count stays.
  ASSERT_EQ(sc.means.m.size(), 15u);
  ASSERT_EQ(sc.opacities.m.size(), 5u);
  for (int e = 0; e < 3; ++e) {
    EXPECT_EQ(sc.means.m[std::size_t(e)], 100.0 + e);
    EXPECT_EQ(sc.means.v[std::size_t(3 + e)], -(300.0 + e));
  }
  for (std::size_t k = 6; k < 15; ++k) EXPECT_EQ(sc.means.m[k], 0.0) << k;
  EXPECT_EQ(sc.opacities.m[1], 300.0);
  EXPECT_EQ(sc.opacities.v[4], 0.0);
  EXPECT_EQ(sc.means.step, 5);
  EXPECT_TRUE(sc.features.m.empty());  // a group without moments stays without

  // The statistics restart for the new surfels.
  ASSERT_EQ(d.stats().visible_count.size(), 5u);
  for (int c : d.stats().visible_count) EXPECT_EQ(c, 0);
}

TEST(GradientDensify, SplitsAreReproducibleFromTheGenerator) {
  const DensifyOptions o = Options();
  Scene a, b;
  GradientDensify da(o), db(o);
  Observe(&da, {1e-3, 1e-3, 1e-3, 1e-5}, o);
  Observe(&db, {1e-3, 1e-3, 1e-3, 1e-5}, o);
  da.StepEnd(10, a.Target());
  db.StepEnd(10, b.Target());
  EXPECT_TRUE(a.surfels.means_in_tile == b.surfels.means_in_tile);
  EXPECT_EQ(a.rng.State(), b.rng.State());
}

TEST(GradientDensify, GrowthStopsAtTheCap) {
  DensifyOptions o = Options();
  o.max_growth = 1.0;  // the initial count: prune only
  GradientDensify d(o);
  Scene sc;
  Observe(&d, {1e-3, 1e-3, 1e-3, 1e-3}, o);
  d.StepEnd(10, sc.Target());
  EXPECT_EQ(sc.surfels.size(), 3);
  EXPECT_EQ(sc.means.m.size(), 9u);
}

TEST(GradientDensify, OutsideItsIterationsOnlyRestartsTheStatistics) {
  const DensifyOptions o = Options();
  GradientDensify d(o);
  Scene sc;
  Observe(&d, {1e-3, 1e-3, 1e-3, 1e-5}, o);
  d.StepEnd(o.stop + o.every, sc.Target());
  EXPECT_EQ(sc.surfels.size(), 4);
  EXPECT_EQ(sc.means.m.size(), 12u);
  for (int c : d.stats().visible_count) EXPECT_EQ(c, 0);
}

TEST(GradientDensify, AveragesTheReferenceGradientOverTheViewsThatSawASurfel) {
  const DensifyOptions o = Options();
  GradientDensify d(o);
  splat::DensifyStats* raw = d.BeforeBackward(2);
  raw->grad2d_norm_sum = {4e-4, 0.0};
  raw->visible_count = {1, 0};
  d.AfterBackward({0, 800.0});  // ReferenceNdcGrad = raw / 2
  raw = d.BeforeBackward(2);
  EXPECT_EQ(raw->visible_count[0], 0);  // each view starts from zero
  raw->grad2d_norm_sum = {2e-4, 1e-4};
  raw->visible_count = {1, 1};
  d.AfterBackward({1, 1600.0});  // ReferenceNdcGrad = raw
  EXPECT_DOUBLE_EQ(d.stats().grad2d_norm_sum[0],
                   ReferenceNdcGrad(4e-4, 800, 800) + ReferenceNdcGrad(2e-4, 1600, 800));
  EXPECT_DOUBLE_EQ(d.stats().grad2d_norm_sum[0], 2e-4 + 2e-4);
  EXPECT_DOUBLE_EQ(d.stats().grad2d_norm_sum[1], 1e-4);
  EXPECT_EQ(d.stats().visible_count[0], 2);
  EXPECT_EQ(d.stats().visible_count[1], 1);
}

TEST(GradientDensify, IsTheDefaultOnlyWhenDensificationIsOn) {
  OptimiseOptions o;
  EXPECT_NE(dynamic_cast<GradientDensify*>(DefaultDensifyStrategy(o).get()), nullptr);
  o.densify = false;
  EXPECT_EQ(DefaultDensifyStrategy(o), nullptr);
}

// A strategy that records the trainer's calls and, at the end of iteration 2, drops the last surfel.
class Recorder final : public DensifyStrategy {
 public:
  std::vector<std::string> calls;
  std::vector<BackwardInfo> infos;
  int seen_after_backward = 0;
  splat::DensifyStats* BeforeBackward(int surfels) override {
    calls.push_back("before " + std::to_string(surfels));
    stats_.Reset(surfels);
    return &stats_;
  }
  void AfterBackward(const BackwardInfo& info) override {
    calls.push_back("after");
    infos.push_back(info);
    for (int c : stats_.visible_count) seen_after_backward += c;
  }
  void StepEnd(int iteration, const DensifyTarget& t) override {
    calls.push_back("end " + std::to_string(iteration));
    if (iteration != 2) return;
    std::vector<int> keep(std::size_t(t.surfels->size() - 1));
    for (std::size_t i = 0; i < keep.size(); ++i) keep[i] = int(i);
    *t.surfels = SelectSurfels(*t.surfels, keep);
    for (const SurfelMoments& m : t.moments) m.group->Select(keep, m.width);
  }
  void Reset(int surfels) override { calls.push_back("reset " + std::to_string(surfels)); }

 private:
  splat::DensifyStats stats_;
};

TEST(Trainer, CallsItsDensifyStrategyAroundEachStep) {
  SceneModel model;
  model.surfels = tiny::TinySurfels();
  auto recorder = std::make_unique<Recorder>();
  Recorder* r = recorder.get();
  Trainer t({tiny::TinyView()}, model, tiny::TinyOptions(), 3.0, 0.5, std::move(recorder));
  for (int it = 0; it < 3; ++it) EXPECT_EQ(t.Step().view, 0);
  const std::vector<std::string> expected = {"before 36", "after",     "end 1", "before 36", "after",
                                             "end 2",     "before 35", "after", "end 3"};
  EXPECT_EQ(r->calls, expected);
  ASSERT_EQ(r->infos.size(), 3u);
  EXPECT_EQ(r->infos[0].view, 0);
  EXPECT_EQ(r->infos[0].loss_pixels, 24.0 * 24.0);  // no mask: every pixel
  EXPECT_GT(r->seen_after_backward, 0);             // the backward pass filled the strategy's statistics
  EXPECT_EQ(t.model().surfels.size(), 35);
  // The moments followed the surfels (and the third step ran on them).
  for (const auto& [name, g] : t.SaveState().groups) {
    if (name == "means" || name == "features") {
      EXPECT_EQ(g.m.size(), 35u * 3) << name;
    }
  }
  t.LoadState(t.SaveState());
  EXPECT_EQ(r->calls.back(), "reset 35");
}

}  // namespace
}  // namespace satsplat::optim
