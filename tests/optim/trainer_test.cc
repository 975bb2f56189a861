#include "optim/trainer.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <atomic>

#include "geo/sun.h"
#include "optim/adam.h"
#include "optim/model.h"
#include "optim/patch_scene.h"
#include "optim/resident_step.h"
#include "splat/backend.h"
#include "splat/image_formation.h"
#include "test_main.h"
#include "util/error.h"
#include "util/rng.h"

namespace satsplat::optim {
namespace {

using testing::FastOptions;
using testing::Patch;
using testing::View;
using testing::Views;

TEST(Adam, MinimisesAQuadratic) {
  AdamGroup g;
  g.learning_rate = 0.1;
  std::vector<double> x = {3.0, -2.0};
  for (int it = 0; it < 500; ++it) {
    const std::vector<double> grad = {2 * (x[0] - 1), 2 * (x[1] + 0.5)};
    g.Update(x.data(), grad.data(), 2, AdamOptions{});
  }
  EXPECT_NEAR(x[0], 1.0, 1e-2);
  EXPECT_NEAR(x[1], -0.5, 1e-2);
  g.Select({1}, 1);
  EXPECT_EQ(g.m.size(), 1u);
  g.AppendZeros(2, 1);
  EXPECT_EQ(g.m.size(), 3u);
  EXPECT_EQ(g.v[2], 0.0);
}

TEST(Densify, SplitOpacityKeepsThePairsTransmittance) {
  for (double a : {0.01, 0.3, 0.9, 0.999}) {
    const double h = SplitOpacity(a);
    EXPECT_NEAR(1 - (1 - h) * (1 - h), a, 1e-12);
  }
}

// The densification statistic of a surfel does not depend on how large a crop around it the view is: the raw
// pixel gradient of a mean loss shrinks with the pixel count (and the old x (max(W, H) / 2) conversion with it,
// which made the 3DGS threshold select every surfel of a small crop), ReferenceNdcGrad does not.
TEST(Densify, StatisticIsIndependentOfTheCropSize) {
  const auto truth = Patch(true, 1);
  const auto init = Patch(false, 2);
  auto stats_for = [&](int size, double* loss_pixels) {
    splat::AffineCamera cam = View(10.0);
    cam.b += Eigen::Vector2d::Constant(0.5 * (size - cam.width));
    cam.width = cam.height = size;
    splat::RenderOptions ro;
    const auto target = splat::Render<float>(truth, cam, ro).features;
    splat::RenderState<float> state;
    const auto out = splat::Render<float>(init, cam, ro, &state);
    splat::OutputGrads<float> og;
    L1Loss<float>(out.features, target, nullptr, &og.features);
    splat::DensifyStats st;
    st.Reset(init.size());
    splat::RenderGrads<float> rg;
    splat::RenderBackward<float>(init, cam, ro, state, og, &rg, &st);
    *loss_pixels = double(size) * size;
    return st;
  };
  double px_small = 0, px_large = 0;
  const splat::DensifyStats small = stats_for(48, &px_small), large = stats_for(192, &px_large);
  // Float sums over pixels in another tile order: agreement to a small fraction of the largest statistic.
  double largest = 0;
  for (double g : small.grad2d_norm_sum) largest = std::max(largest, g);
  const double tol = 1e-3 * largest;
  int compared = 0;
  for (int i = 0; i < init.size(); ++i) {
    if (small.visible_count[std::size_t(i)] == 0 || small.grad2d_norm_sum[std::size_t(i)] < 1e-9) continue;
    const double a = ReferenceNdcGrad(small.grad2d_norm_sum[std::size_t(i)], px_small, 800);
    const double b = ReferenceNdcGrad(large.grad2d_norm_sum[std::size_t(i)], px_large, 800);
    EXPECT_NEAR(a, b, ReferenceNdcGrad(tol, px_small, 800)) << "surfel " << i;
    // The raw statistic itself scales with 1 / pixel count.
    EXPECT_NEAR(large.grad2d_norm_sum[std::size_t(i)] * px_large / px_small, small.grad2d_norm_sum[std::size_t(i)],
                tol);
    ++compared;
  }
  EXPECT_GT(compared, 100);
}

// Psnr against the formula computed directly: rendered values clamped to [0, 1], mask-weighted mean of the squared
// errors over the pixels with a positive weight; small images on one thread, large ones on the threads.
TEST(TrainerPsnr, EqualsTheMaskWeightedFormula) {
  Rng rng(satsplat::testing::TestSeed());
  for (const auto& [h, w] : {std::pair{5, 7}, std::pair{90, 110}}) {
    splat::Image<float> a(3, h, w), b(3, h, w), mask(1, h, w);
    for (float& v : a.data) v = float(rng.Uniform(-0.2, 1.2));  // some outside [0, 1]: clamped
    for (float& v : b.data) v = float(rng.Uniform(0.0, 1.0));
    for (float& v : mask.data) v = float(rng.Uniform(-0.5, 1.0));  // negative weights count as excluded
    for (const bool masked : {false, true}) {
      double se = 0, count = 0;
      for (std::size_t i = 0; i < a.data.size(); ++i) {
        const double m = masked ? mask.data[i % a.plane()] : 1.0;
        if (m <= 0) continue;
        const double d = std::clamp(double(a.data[i]), 0.0, 1.0) - b.data[i];
        se += m * d * d;
        count += m;
      }
      EXPECT_NEAR(Psnr(a, b, masked ? &mask : nullptr), -10.0 * std::log10(se / count), 1e-9) << h << masked;
    }
  }
  const splat::Image<float> same(3, 4, 4, 0.5f);
  EXPECT_EQ(Psnr(same, same), 99.0);  // no error: the documented cap
}

TEST(Trainer, LowersTheImageLossTowardsTheTruth) {
  const auto truth = Patch(true, 1);
  SceneModel init;
  init.surfels = Patch(false, 2);
  OptimiseOptions o = FastOptions();
  o.densify = false;
  Trainer t(Views(truth), init, o, 6.0, 0.5);
  double first = 0, last = 0;
  for (int it = 0; it < o.iterations; ++it) {
    const StepStats s = t.Step();
    if (it < 4) first += s.loss_img / 4;
    if (it >= o.iterations - 4) last += s.loss_img / 4;
    EXPECT_TRUE(std::isfinite(s.loss_total));
  }
  EXPECT_LT(last, 0.9 * first);
}

TEST(Trainer, DensifyKeepsOptimiserStateConsistent) {
  const auto truth = Patch(true, 1);
  SceneModel init;
  init.surfels = Patch(false, 2);
  init.surfels.opacity_logits(0) = -8.0f;  // below the pruning opacity
  OptimiseOptions o = FastOptions();
  o.densification.grad_threshold = 0;  // every visible surfel grows
  o.densification.max_growth = 1.5;
  Trainer t(Views(truth), init, o, 6.0, 0.5);
  for (int it = 0; it < 10; ++it) t.Step();
  const int n = t.model().surfels.size();
  EXPECT_NE(n, init.surfels.size());
  EXPECT_LE(n, int(1.5 * init.surfels.size()) + 2);
  const TrainerState s = t.SaveState();
  for (const auto& [name, g] : s.groups) {
    if (name == "means") {
      EXPECT_EQ(g.m.size(), std::size_t(3 * n));
    }
    if (name == "opacities") {
      EXPECT_EQ(g.m.size(), std::size_t(n));
    }
  }
  t.Step();  // and the next step runs on the new arrays
}

// Densification runs at its steps up to `stop`, but not at the run's last iteration even when `stop` allows it:
// what it split or cloned there would leave untrained (the refine stage's cycles densify until their end).
TEST(Trainer, DoesNotDensifyAtTheLastIteration) {
  const auto truth = Patch(true, 1);
  SceneModel init;
  init.surfels = Patch(false, 2);
  OptimiseOptions o = FastOptions();
  o.iterations = 20;
  o.densification.stop = 20;
  o.densification.grad_threshold = 0;  // every visible surfel grows
  o.densification.max_growth = 3;
  Trainer t(Views(truth), init, o, 6.0, 0.5);
  for (int it = 0; it < 10; ++it) t.Step();
  const int after_first = t.model().surfels.size();
  EXPECT_GT(after_first, init.surfels.size()) << "densified at iteration 10";
  for (int it = 10; it < 19; ++it) t.Step();
  const int before_last = t.model().surfels.size();
  t.Step();
  EXPECT_EQ(t.iteration(), 20);
  EXPECT_EQ(t.model().surfels.size(), before_last) << "densified at the last iteration";
  // With one more iteration to go, iteration 20 is a densification step like 10.
  o.iterations = 21;
  Trainer u(Views(truth), init, o, 6.0, 0.5);
  for (int it = 0; it < 20; ++it) u.Step();
  EXPECT_GT(u.model().surfels.size(), before_last);
}

TEST(Trainer, ResumedRunMatchesAnUninterruptedOneBitForBit) {
  const auto truth = Patch(true, 1);
  SceneModel init;
  init.surfels = Patch(false, 2);
  const OptimiseOptions o = FastOptions();
  Trainer a(Views(truth), init, o, 6.0, 0.5);
  for (int it = 0; it < 20; ++it) a.Step();
  const TrainerState mid = a.SaveState();
  for (int it = 0; it < 15; ++it) a.Step();
  Trainer b(Views(truth), init, o, 6.0, 0.5);
  b.LoadState(mid);
  for (int it = 0; it < 15; ++it) b.Step();
  ASSERT_EQ(a.model().surfels.size(), b.model().surfels.size());
  EXPECT_TRUE(a.model().surfels.means_in_tile == b.model().surfels.means_in_tile);
  EXPECT_TRUE(a.model().surfels.features == b.model().surfels.features);
  EXPECT_TRUE(a.model().radiometry[1].ambient == b.model().radiometry[1].ambient);
}

// The opacity entropy pushes only the surfels the step's terms reach: a surfel at the candidates' upper-layer
// opacity (0.3) that no view sees keeps it (Adam would move it by the full opacity rate per step on the entropy
// alone, and prune it in ~60 iterations), while the seen surfels' opacities move.
TEST(Trainer, OpacityEntropyLeavesUnreachedSurfelsAlone) {
  SceneModel model;
  model.surfels = Patch(false, 3);
  const int n = model.surfels.size();
  splat::Surfels<float> far = Patch(false, 4);
  far = SelectSurfels(far, {0});
  far.means_in_tile.row(0) << 200.0f, 200.0f, 0.0f;  // outside every view
  far.opacity_logits(0) = float(std::log(0.3 / 0.7));
  AppendSurfels(far, &model.surfels);
  OptimiseOptions o;
  o.iterations = 5;
  o.shadows = false;
  o.multiscale = false;
  o.densify = false;
  ASSERT_GT(o.weights.ent, 0.0);
  std::vector<TrainingView> views;
  for (double az : {0.0, 120.0}) {
    TrainingView v;
    v.camera = View(az);
    v.target = splat::Render<float>(Patch(true, 3), v.camera, splat::RenderOptions{}).features;
    views.push_back(v);
  }
  Trainer t(views, model, o, 6.0, 0.5);
  for (int k = 0; k < 5; ++k) t.Step();
  EXPECT_EQ(t.model().surfels.opacity_logits(n), model.surfels.opacity_logits(n));
  EXPECT_EQ(t.model().surfels.means_in_tile.row(n), model.surfels.means_in_tile.row(n));
  int moved = 0;
  for (int i = 0; i < n; ++i) moved += t.model().surfels.opacity_logits(i) != model.surfels.opacity_logits(i);
  EXPECT_GT(moved, n / 2);
}

TEST(Trainer, DepthUnitIsTheRobustHalfRangeOfTheAltitudes) {
  splat::RowsOf<float, 3> m(1001, 3);
  m.setZero();
  for (int i = 0; i <= 1000; ++i) m(i, 2) = float(i) * 0.02f;  // 0 .. 20 m, uniformly
  m(0, 2) = -500.0f;                                           // one outlier at each end
  m(1000, 2) = 900.0f;
  EXPECT_NEAR(DepthUnitM(m), 0.5 * (19.8 - 0.2), 0.05);
  m.col(2).setConstant(3.0f);  // flat: the floor
  EXPECT_EQ(DepthUnitM(m), kMinDepthUnitM);
  EXPECT_EQ(DepthUnitM(splat::RowsOf<float, 3>(0, 3)), kMinDepthUnitM);
}

TEST(Trainer, DistortionInNdcIsTheMetricOneOverTheDepthUnitSquared) {
  const auto truth = Patch(true, 1);
  SceneModel init;
  init.surfels = Patch(true, 3);  // a 3 m block: mixed pixels at its edges have distortion
  OptimiseOptions o = FastOptions();
  o.multiscale = false;
  o.densify = false;
  o.distortion_ndc = false;
  Trainer metres(Views(truth), init, o, 6.0, 0.5);
  o.distortion_ndc = true;
  Trainer ndc(Views(truth), init, o, 6.0, 0.5);
  // The patch's altitudes are 0 and 3 m (the block is 25 % of it): the quantiles are 0 and 3 m.
  ASSERT_NEAR(ndc.depth_unit_m(), 1.5, 1e-6);
  const StepStats a = metres.Step(), b = ndc.Step();
  ASSERT_GT(a.loss_dist, 0);
  EXPECT_NEAR(b.loss_dist, a.loss_dist / (ndc.depth_unit_m() * ndc.depth_unit_m()), 1e-6 * a.loss_dist);
}

TEST(Trainer, RejectsBadOptions) {
  SceneModel init;
  init.surfels = Patch(false, 2);
  OptimiseOptions o = FastOptions();
  o.iterations = -1;
  EXPECT_ANY_THROW(Trainer(Views(Patch(true, 1)), init, o, 6.0, 0.5));
  EXPECT_ANY_THROW(Trainer({}, init, FastOptions(), 6.0, 0.5));
}

// A backend that renders with the CPU rasterizer and counts its calls; `device` makes it a device backend with
// `free_bytes` of memory, whose plan the Trainer checks.
class CountingBackend final : public splat::RasterBackend {
 public:
  explicit CountingBackend(bool device = false, std::size_t free_bytes = 0)
      : device_(device), free_bytes_(free_bytes) {}
  std::string name() const override { return "counting"; }
  bool on_device() const override { return device_; }
  splat::RenderOutputs<float> Render(const splat::Surfels<float>& s, const splat::AffineCamera& cam,
                                     const splat::RenderOptions& o, splat::RenderState<float>* st) const override {
    ++renders;
    return splat::RenderCpu(s, cam, o, st);
  }
  void BackwardAdd(const splat::Surfels<float>& s, const splat::AffineCamera& cam, const splat::RenderOptions& o,
                   const splat::RenderState<float>& st, const splat::OutputGrads<float>& og,
                   splat::Surfels<float>* g, Eigen::Vector2d* gb, splat::DensifyStats* stats) const override {
    ++backwards;
    splat::RenderBackwardAddCpu(s, cam, o, st, og, g, gb, stats);
  }
  std::size_t MemoryAvailableBytes() const override { return free_bytes_; }
  mutable std::atomic<int> renders{0}, backwards{0};

 private:
  bool device_;
  std::size_t free_bytes_;
};

// OptimiseOptions::backend takes every render of a step (the main and sun views, the geometric terms, the
// multi-scale refinement's novel view, RenderView) and changes nothing else: a run on a backend that is the CPU
// rasterizer is the CPU run, bit for bit, through densification.
TEST(TrainerBackend, EveryRenderRunsOnTheBackendAndTheRunIsTheCpusBitForBit) {
  const auto truth = Patch(true, 1);
  SceneModel init;
  init.surfels = Patch(false, 2);
  OptimiseOptions o = FastOptions();
  o.iterations = 22;
  o.densification.grad_threshold = 0;  // densify at 10 and 20
  Trainer cpu(Views(truth), init, o, 6.0, 0.5);
  CountingBackend backend;
  o.backend = &backend;
  Trainer other(Views(truth), init, o, 6.0, 0.5);
  for (int it = 0; it < o.iterations; ++it) {
    cpu.Step();
    other.Step();
  }
  // Per step: the main and sun renders and the refinement's novel view, each with its backward.
  EXPECT_GE(backend.renders.load(), 3 * o.iterations);
  EXPECT_EQ(backend.backwards.load(), backend.renders.load());
  ASSERT_EQ(cpu.model().surfels.size(), other.model().surfels.size());
  EXPECT_GT(cpu.model().surfels.size(), init.surfels.size());
  EXPECT_TRUE(cpu.model().surfels.means_in_tile == other.model().surfels.means_in_tile);
  EXPECT_TRUE(cpu.model().surfels.opacity_logits == other.model().surfels.opacity_logits);
  EXPECT_TRUE(cpu.model().surfels.features == other.model().surfels.features);
  const int before = backend.renders.load();
  EXPECT_EQ(cpu.RenderView(1).data, other.RenderView(1).data);
  EXPECT_EQ(backend.renders.load(), before + 2);  // the view and its sun view
  // Without shadows: one render and one backward of the training view, the novel view's.
  OptimiseOptions flat = FastOptions();
  flat.shadows = false;
  flat.multiscale = false;
  CountingBackend plain;
  flat.backend = &plain;
  Trainer t(Views(truth), init, flat, 6.0, 0.5);
  for (int it = 0; it < 3; ++it) t.Step();
  EXPECT_EQ(plain.renders.load(), 3);
  EXPECT_EQ(plain.backwards.load(), 3);
}

// On a device backend the Trainer plans the memory of its largest step and refuses a tile that cannot fit, at its
// construction (the start of the stage), naming compute.gpu_memory_gb; the CPU is never planned.
TEST(TrainerBackend, RefusesATileWhosePlanExceedsTheDeviceMemory) {
  SceneModel init;
  init.surfels = Patch(false, 2);
  const auto views = Views(Patch(true, 1));
  OptimiseOptions o = FastOptions();
  const CountingBackend small_device(true, std::size_t(1) << 20), large_device(true, std::size_t(64) << 30),
      cpu_like(false, 0);
  o.backend = &large_device;
  const Trainer fits(views, init, o, 6.0, 0.5);
  const DeviceMemoryPlan plan = fits.PlanDeviceMemory();
  EXPECT_GT(plan.bytes, std::size_t(1) << 20);
  EXPECT_EQ(plan.surfels, int(std::ceil(o.densification.max_growth * init.surfels.size())));
  EXPECT_EQ(plan.view_width, 48);
  EXPECT_GT(plan.sun_width, 48);  // the sun view is larger than the main view (sun_margin_factor)
  // The resident step's buffers are part of it: its surfels' arrays at the planned count, and the images.
  EXPECT_GT(plan.resident_bytes, ResidentSurfelBytes(plan.surfels, 3));
  EXPECT_LT(plan.resident_bytes, plan.bytes);
  o.backend = &small_device;
  try {
    Trainer t(views, init, o, 6.0, 0.5);
    ADD_FAILURE() << "a 1 MiB device took the tile";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("compute.gpu_memory_gb"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("counting"), std::string::npos) << e.what();
  }
  o.backend = &large_device;
  o.gpu_memory_gb = double(plan.bytes) / double(1ull << 30) / 2;  // the budget, not the free memory, binds
  EXPECT_THROW(Trainer(views, init, o, 6.0, 0.5), Error);
  o.backend = &cpu_like;  // no device: no plan, whatever the budget
  EXPECT_NO_THROW(Trainer(views, init, o, 6.0, 0.5));
  // Without densification the plan is for the surfels there are; the pseudo views of the refine stage count.
  o.backend = &large_device;
  o.gpu_memory_gb = 0;
  o.densify = false;
  Trainer still(views, init, o, 6.0, 0.5);
  EXPECT_EQ(still.PlanDeviceMemory().surfels, init.surfels.size());
  EXPECT_LT(still.PlanDeviceMemory().bytes, plan.bytes);
  FixedRadiometryView big;
  big.view = views[0];
  big.view.camera.width = big.view.camera.height = 96;
  big.view.target = splat::Image<float>(3, 96, 96, 0.5f);
  still.SetExtraViews({big}, 1.0);
  EXPECT_EQ(still.PlanDeviceMemory().view_width, 96);
}

}  // namespace
}  // namespace satsplat::optim
