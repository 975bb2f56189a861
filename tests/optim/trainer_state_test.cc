// The trainer's checkpoint state by optimiser group, and the image-formation options it renders with.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "optim/trainer.h"
#include "test_main.h"
#include "tiny_scene.h"

namespace satsplat::optim {
namespace {

Trainer TinyTrainer(int views) {
  SceneModel model;
  model.surfels = tiny::TinySurfels();
  return Trainer(std::vector<TrainingView>(std::size_t(views), tiny::TinyView()), model, tiny::TinyOptions(), 3.0,
                 0.5);
}

// The tiny scene's surfels, uneven and tilted, so that L_refine has a gradient (on the flat grid it has none).
splat::Surfels<float> UnevenTinySurfels() {
  splat::Surfels<float> s = tiny::TinySurfels();
  for (int k = 0; k < s.size(); ++k) {
    s.means_in_tile(k, 2) = float(0.4 * std::sin(1.7 * k));
    s.quats.row(k) << 1.0f, float(0.2 * std::cos(k)), float(0.2 * std::sin(k)), 0.0f;
  }
  return s;
}

// The names are the checkpoint schema's (jobs/checkpoint.h): per-surfel groups, then four groups per image.
TEST(TrainerState, NamesTheOptimiserGroupsAsCheckpointsDo) {
  const Trainer t = TinyTrainer(2);
  std::vector<std::string> names;
  for (const auto& [name, g] : t.SaveState().groups) names.push_back(name);
  const std::vector<std::string> expected = {
      "means",        "quats",         "scales",           "opacities", "features", "refine/means",
      "refine/quats", "refine/scales", "refine/opacities", "gain/0",    "bias/0",   "ambient/0",
      "offset/0",     "gain/1",        "bias/1",           "ambient/1", "offset/1"};
  EXPECT_EQ(names, expected);
}

// The refinement step keeps its own moments: after one iteration the main groups' moments are those of a run
// without refinement, and the refine groups hold the refinement's.
TEST(TrainerState, RefineStepLeavesTheMainMomentsAlone) {
  SceneModel model;
  model.surfels = UnevenTinySurfels();
  OptimiseOptions o = tiny::TinyOptions();
  o.densify = false;
  o.lr.rotations = 1e-3;
  Trainer plain({tiny::TinyView()}, model, o, 3.0, 0.5);
  o.multiscale = true;
  Trainer refined({tiny::TinyView()}, model, o, 3.0, 0.5);
  EXPECT_EQ(plain.Step().loss_refine, 0.0);
  EXPECT_GT(refined.Step().loss_refine, 0.0);
  const TrainerState a = plain.SaveState(), b = refined.SaveState();
  ASSERT_EQ(b.groups.size(), a.groups.size());
  int refine_groups = 0;
  for (std::size_t k = 0; k < a.groups.size(); ++k) {
    const auto& [name, ga] = a.groups[k];
    const AdamGroup& gb = b.groups[k].second;
    if (name.rfind("refine/", 0) == 0) {
      EXPECT_TRUE(ga.m.empty()) << name;
      EXPECT_TRUE(std::any_of(gb.m.begin(), gb.m.end(), [](double x) { return x != 0; })) << name;
      EXPECT_EQ(gb.step, 1) << name;
      ++refine_groups;
      continue;
    }
    EXPECT_EQ(ga.m, gb.m) << name;
    EXPECT_EQ(ga.v, gb.v) << name;
    EXPECT_EQ(ga.step, gb.step) << name;
  }
  EXPECT_EQ(refine_groups, 4);
}

// Folded into the main step (refine.own_step = false), L_refine's gradient goes through the main moments and the
// refine groups stay empty.
TEST(TrainerState, FoldedRefineStepUsesTheMainMomentsOnly) {
  SceneModel model;
  model.surfels = UnevenTinySurfels();
  OptimiseOptions o = tiny::TinyOptions();
  o.densify = false;
  Trainer plain({tiny::TinyView()}, model, o, 3.0, 0.5);
  o.multiscale = true;
  o.refine.own_step = false;
  Trainer folded({tiny::TinyView()}, model, o, 3.0, 0.5);
  plain.Step();
  EXPECT_GT(folded.Step().loss_refine, 0.0);
  const TrainerState a = plain.SaveState(), b = folded.SaveState();
  bool geometry_differs = false;
  for (std::size_t k = 0; k < b.groups.size(); ++k) {
    const auto& [name, g] = b.groups[k];
    if (name.rfind("refine/", 0) == 0) {
      EXPECT_TRUE(g.m.empty()) << name;
    }
    if (name == "means" || name == "quats" || name == "scales" || name == "opacities")
      geometry_differs = geometry_differs || g.m != a.groups[k].second.m;
  }
  EXPECT_TRUE(geometry_differs);
}

TEST(TrainerState, LoadsEveryGroupByName) {
  Trainer a = TinyTrainer(2);
  a.Step();
  a.Step();
  TrainerState s = a.SaveState();
  for (auto& [name, g] : s.groups) {
    g.learning_rate = double(name.size());  // a mark per group
    g.step = 7;
  }
  Trainer b = TinyTrainer(2);
  b.LoadState(s);
  const TrainerState back = b.SaveState();
  ASSERT_EQ(back.groups.size(), s.groups.size());
  for (std::size_t k = 0; k < s.groups.size(); ++k) {
    EXPECT_EQ(back.groups[k].first, s.groups[k].first);
    EXPECT_EQ(back.groups[k].second.learning_rate, s.groups[k].second.learning_rate) << s.groups[k].first;
    EXPECT_EQ(back.groups[k].second.m, s.groups[k].second.m) << s.groups[k].first;
    EXPECT_EQ(back.groups[k].second.step, 7) << s.groups[k].first;
  }
}

TEST(TrainerState, RejectsUnknownGroupsAndMissingImages) {
  Trainer t = TinyTrainer(1);
  TrainerState s = t.SaveState();
  s.groups.emplace_back("momentum", AdamGroup{});
  EXPECT_ANY_THROW(t.LoadState(s));
  s.groups.back().first = "gain/1";  // the job has one image
  try {
    t.LoadState(s);
    ADD_FAILURE() << "a group of a missing image was accepted";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("missing image"), std::string::npos) << e.what();
  }
  s.groups.back().first = "colour/0";
  EXPECT_ANY_THROW(t.LoadState(s));
}

TEST(Trainer, ImageFormationOptionsFollowTheOptimiseOptions) {
  OptimiseOptions o;
  for (const bool flag : {false, true}) {
    o.shadow_density = flag ? 0.7 : 0.2;
    o.normalise_altitude = flag;
    o.median_receiver = !flag;
    o.shadow_receiver_gradient = flag;
    o.shadow_caster_gradient = !flag;
    const splat::ImageFormationOptions fo = ImageFormationOptionsOf(o);
    EXPECT_EQ(fo.shadow_density, o.shadow_density);
    EXPECT_EQ(fo.normalise_altitude, flag);
    EXPECT_EQ(fo.median_receiver, !flag);
    EXPECT_EQ(fo.receiver_gradient, flag);
    EXPECT_EQ(fo.caster_gradient, !flag);
  }
}

}  // namespace
}  // namespace satsplat::optim
