// The refine stage (jobs/stages/refine.cc) on the tiny scene with this build's in-tree workers, on a tiny
// schedule: its outputs, the before/after DSM scores in metrics.json, a resume that asks the worker nothing, and
// a worker that cannot start.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "io/model_store.h"
#include "io/raster.h"
#include "jobs/checkpoint.h"
#include "jobs/tile_job.h"
#include "splat/camera.h"
#include "synth/truth_view.h"
#include "synth_scene.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/interrupt.h"
#include "util/options.h"

namespace satsplat::jobs {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

const testing::SynthScene& Tiny() {
  static const testing::SynthScene scene = testing::MakeSynthScene("refine_stage", "tiny", 11);
  return scene;
}

std::string InTreeWorker(const std::string& backend) {
  return std::string(SATSPLAT_EXE) + " --log-level warn worker --backend " + backend;
}

// A short geometric stage, then `cycles` refinement cycles of 3 views of 64 px and 10 iterations.
TileJobOptions Options(const std::string& name, const std::string& worker, int cycles) {
  TileJobOptions o;
  o.dataset = Tiny().dir;
  o.out = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(o.out);
  o.config.initialise.dsm = Tiny().init_dsm.string();
  o.config.optimise.iterations = 10;
  o.config.optimise.densification.every = 10;
  o.config.optimise.densification.start = 10;
  o.config.optimise.densification.stop = 10;
  o.config.job.checkpoint_every = 10;
  o.config.exports.renders = false;
  o.config.exports.ply = false;
  o.config.refine.worker = worker;
  o.config.refine.cycles = cycles;
  o.config.refine.pseudo_views = 3;
  o.config.refine.iterations = 10;
  o.config.refine.sampler.image_size = 64;
  o.config.refine.densify_start = 5;
  o.config.refine.densify_every = 5;
  return o;
}

json ReadJson(const fs::path& p) { return json::parse(ReadTextFile(p)); }

TEST(RefineStage, IdentityWorkerRunsResumesWithoutTheWorkerAndKeepsTheDsm) {
  const TileJobOptions o = Options("satsplat_refine_identity", InTreeWorker("identity"), 2);
  const TileJobResult r = RunTileJob(o);
  ASSERT_TRUE(r.complete);
  for (const char* f : {"refine/model.h5", "refine/dsm.tif", "refine/dsm_before.tif", "refine/summary.json",
                        "refine/cycle_0/manifest.json", "refine/cycle_1/model.h5", "refine/cycle_1/view_0002.tif",
                        "refine/cycle_1/input_0002.tif"}) {
    EXPECT_TRUE(fs::exists(o.out / f)) << f;
  }
  const json summary = ReadJson(o.out / "refine/summary.json")["refine"];
  EXPECT_EQ(summary["worker_backend"], "identity");
  EXPECT_EQ(summary["worker_requests_this_run"], 6);
  const json manifest = ReadJson(o.out / "refine/cycle_1/manifest.json");
  EXPECT_EQ(manifest["views"].size(), 3u);
  EXPECT_TRUE(manifest["complete"].get<bool>());
  EXPECT_GE(manifest["views"][0]["sun"]["elevation_deg"].get<double>(), 45.0);
  // metrics.json: the DSM's MAE_reg before and after the stage; identity (self-distillation) keeps it.
  const json m = ReadJson(r.metrics_json);
  ASSERT_TRUE(m.contains("refine_mae_reg_before_m")) << m.dump();
  const double before = m["refine_mae_reg_before_m"], after = m["refine_mae_reg_after_m"];
  EXPECT_LE(after, before + 0.02) << before << " -> " << after;
  EXPECT_DOUBLE_EQ(m["mae_reg_m"].get<double>(), after);  // the exported model is the refine stage's
  const io::StoredModel first = io::ReadModelHdf5(o.out / "refine/model.h5");

  // Killed during cycle 1's training: its model and the stage's outputs are gone, its views are on disk.
  fs::remove(o.out / "refine/cycle_1/model.h5");
  fs::remove(o.out / "refine/model.h5");
  const TileJobResult again = RunTileJob(o);
  ASSERT_TRUE(again.complete);
  const json resumed = ReadJson(o.out / "refine/summary.json")["refine"];
  EXPECT_EQ(resumed["worker_requests_this_run"], 0);  // the views of the cycle were not refined again
  EXPECT_EQ(resumed["views_reused_this_run"], 3);
  EXPECT_EQ(resumed["cycles_reused"], 1);
  // And the resumed cycle trains to the same model.
  const io::StoredModel second = io::ReadModelHdf5(o.out / "refine/model.h5");
  ASSERT_EQ(second.surfels.size(), first.surfels.size());
  EXPECT_EQ(second.surfels.means_in_tile, first.surfels.means_in_tile);
}

// Also: the rank's GPU reaches the worker as its CUDA_VISIBLE_DEVICES (an index into ours), and the cycle's
// step profile is in the summary.
TEST(RefineStage, ClassicalWorkerRunsOnATinySchedule) {
  // At the info level, so the worker logs the GPU it was given.
  TileJobOptions o =
      Options("satsplat_refine_classical", std::string(SATSPLAT_EXE) + " worker --backend classical", 1);
  ASSERT_EQ(::setenv("CUDA_VISIBLE_DEVICES", "3,5", 1), 0);
  o.gpu_device = 1;
  const TileJobResult r = RunTileJob(o);
  ::unsetenv("CUDA_VISIBLE_DEVICES");
  ASSERT_TRUE(r.complete);
  const json summary = ReadJson(o.out / "refine/summary.json")["refine"];
  EXPECT_EQ(summary["worker_backend"], "classical");
  EXPECT_EQ(summary["worker_requests_this_run"], 3);
  const std::string worker_log = ReadTextFile(o.out / "refine/worker.log");
  EXPECT_NE(worker_log.find("CUDA_VISIBLE_DEVICES=5"), std::string::npos) << worker_log;
  const json profile = summary["cycles_this_run"][0]["step_profile"];
  EXPECT_EQ(profile["steps"], o.config.refine.iterations);
  EXPECT_GT(profile["ms_per_step"]["total"].get<double>(), 0.0);
  const json m = ReadJson(r.metrics_json);
  EXPECT_TRUE(std::isfinite(m["refine_mae_reg_after_m"].get<double>()));
  EXPECT_TRUE(fs::exists(o.out / "refine/cycle_0/view_0000.tif"));
}

// Pearson correlation of two equally long sequences.
double Pearson(const std::vector<double>& x, const std::vector<double>& y) {
  const double n = double(x.size());
  double mx = 0, my = 0;
  for (std::size_t i = 0; i < x.size(); ++i) mx += x[i] / n, my += y[i] / n;
  double sxy = 0, sxx = 0, syy = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    sxy += (x[i] - mx) * (y[i] - my), sxx += (x[i] - mx) * (x[i] - mx), syy += (y[i] - my) * (y[i] - my);
  }
  return sxy / std::sqrt(sxx * syy);
}

// The stage sends each pseudo view's camera, sun and frame with its request: the oracle's refined view is the
// truth at the view the manifest records (an affine recolouring of it, so correlated 1 per channel), which it
// could not be with a wrong camera or frame.
TEST(RefineStage, TheOracleGetsEachViewsCameraAndSun) {
  const TileJobOptions o =
      Options("satsplat_refine_oracle", InTreeWorker("oracle") + " --model " + Tiny().dir.string(), 1);
  const TileJobResult r = RunTileJob(o);
  ASSERT_TRUE(r.complete);
  const json summary = ReadJson(o.out / "refine/summary.json")["refine"];
  EXPECT_EQ(summary["worker_backend"], "oracle");
  EXPECT_EQ(summary["worker_requests_this_run"], 3);
  const json manifest = ReadJson(o.out / "refine/cycle_0/manifest.json");
  const synth::TruthScene truth = synth::LoadTruthScene(Tiny().dir);
  const Eigen::Vector3d tile_origin = io::ReadModelHdf5(o.out / "model.h5").origin_utm_h;
  for (const json& v : manifest["views"]) {
    splat::AffineCamera cam;
    for (int k = 0; k < 6; ++k) cam.W(k / 3, k % 3) = v["camera"]["W"][k].get<double>();
    for (int k = 0; k < 2; ++k) cam.b[k] = v["camera"]["b"][k].get<double>();
    cam.width = v["camera"]["width"];
    cam.height = v["camera"]["height"];
    synth::TruthViewOptions to;
    to.sun_dir_in_tile =
        Eigen::Vector3d(v["sun"]["dir_in_tile"][0].get<double>(), v["sun"]["dir_in_tile"][1].get<double>(),
                        v["sun"]["dir_in_tile"][2].get<double>());
    const synth::TruthView tv =
        synth::RenderTruthView(truth.scene, splat::MovedToFrame(cam, tile_origin, truth.origin_utm_h), to);
    const io::Image refined = io::RasterFile(o.out / "refine/cycle_0" / v["view"].get<std::string>()).Read();
    ASSERT_EQ(refined.width, cam.width);
    for (int ch = 0; ch < 3; ++ch) {
      std::vector<double> a, b;
      for (int row = 0; row < cam.height; ++row) {
        for (int col = 0; col < cam.width; ++col) {
          const double want = tv.rgb.at(ch, row, col), got = refined.at(ch, row, col);
          if (got > 0.0 && got < 1.0) a.push_back(want), b.push_back(got);  // not clamped by the recolouring
        }
      }
      ASSERT_GT(a.size(), std::size_t(cam.width * cam.height / 2));
      EXPECT_GT(std::abs(Pearson(a, b)), 0.999) << "view " << v["index"] << " channel " << ch;
    }
  }
}

TEST(RefineStage, AWorkerThatDoesNotExistIsAClearErrorBeforeAnyRefinement) {
  TileJobOptions o = Options("satsplat_refine_noworker", "/nonexistent/satsplat-worker --backend x", 1);
  o.config.optimise.iterations = 1;
  try {
    RunTileJob(o);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("refine.worker"), std::string::npos) << m;
    EXPECT_NE(m.find("cannot start"), std::string::npos) << m;
    EXPECT_NE(m.find("/nonexistent/satsplat-worker"), std::string::npos) << m;
  }
  EXPECT_FALSE(fs::exists(o.out / "refine/cycle_0"));
  EXPECT_FALSE(fs::exists(o.out / "refine/dsm_before.tif"));
}

// SIGTERM in the middle of a refinement cycle's training: the cycle's checkpoint holds the iteration reached and
// its manifest the views refined; the rerun resumes the cycle there and asks the worker for nothing.
TEST(RefineStage, SigtermCheckpointsTheCycleAndTheRerunReusesItsViews) {
  TileJobOptions o = Options("satsplat_refine_sigterm", InTreeWorker("identity"), 1);
  constexpr int kOptimiseSteps = 10, kSignalAtCycleStep = 7;
  auto steps = std::make_shared<int>(0);
  o.on_step = [steps](const optim::StepStats&, int) {
    if (++*steps == kOptimiseSteps + kSignalAtCycleStep) std::raise(SIGTERM);
  };
  ClearInterrupt();  // installs the handlers, as the commands do
  const TileJobResult first = RunTileJob(o);
  EXPECT_TRUE(first.interrupted);
  EXPECT_FALSE(first.complete);
  EXPECT_EQ(ReadCheckpoint(o.out / "refine/cycle_0/checkpoint.h5").iteration, kSignalAtCycleStep);
  EXPECT_EQ(ReadJson(o.out / "refine/cycle_0/manifest.json")["views"].size(), 3u);
  EXPECT_FALSE(fs::exists(o.out / "refine/model.h5"));
  ClearInterrupt();
  o.on_step = nullptr;
  const TileJobResult second = RunTileJob(o);
  ASSERT_TRUE(second.complete);
  const json summary = ReadJson(o.out / "refine/summary.json")["refine"];
  EXPECT_EQ(summary["worker_requests_this_run"], 0);
  EXPECT_EQ(summary["views_reused_this_run"], 3);
  EXPECT_FALSE(fs::exists(o.out / "refine/cycle_0/checkpoint.h5"));  // removed with the finished cycle
}

TEST(RefineStage, SwitchedOffItPassesTheOptimisedModelOn) {
  TileJobOptions o = Options("satsplat_refine_off", InTreeWorker("identity"), 1);
  o.config.optimise.iterations = 1;
  o.config.refine.enabled = false;
  const TileJobResult r = RunTileJob(o);
  ASSERT_TRUE(r.complete);
  EXPECT_FALSE(fs::exists(o.out / "refine/model.h5"));
  EXPECT_FALSE(ReadJson(r.metrics_json).contains("refine_mae_reg_after_m"));
}

TEST(RefineStage, KeysAreChecked) {
  JobConfig c;
  EXPECT_TRUE(c.refine.enabled);
  EXPECT_EQ(c.job.Pipeline(),
            (std::vector<std::string>{"stereo", "views", "initialise", "optimise", "refine", "export"}));
  auto message = [&](const std::string& set) {
    try {
      c.Set(set);
      c.Check();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(message("refine.cycles=-1").find("'refine.cycles'"), std::string::npos);
  EXPECT_NE(message("refine.azimuth_sampling=\"zigzag\"").find("refine.azimuth_sampling"), std::string::npos);
  EXPECT_NE(message("refine.densification.every=0").find("'refine.densification.every'"), std::string::npos);
  EXPECT_NE(message("refine.sun_min_elevation_deg=95").find("'refine.sun_min_elevation_deg'"), std::string::npos);
  c = JobConfig{};
  c.Set("refine.zoom_min=7");
  EXPECT_THROW(c.Check(), OptionError);  // above zoom_max, joint: reported by the whole configuration's check
  c.Set("refine.zoom_max=8");
  EXPECT_NO_THROW(c.Check());
  c.Set("refine.azimuth_sampling=\"random\"");
  EXPECT_NE(c.ToToml().find("azimuth_sampling = 'random'"), std::string::npos);
}

}  // namespace
}  // namespace satsplat::jobs
