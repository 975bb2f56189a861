#include "jobs/tile_job.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <filesystem>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "io/dataset.h"
#include "io/model_store.h"
#include "io/raster.h"
#include "jobs/checkpoint.h"
#include "jobs/stages/registry.h"
#include "sparse_tiff.h"
#include "synth_scene.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/interrupt.h"

namespace satsplat::jobs {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

const testing::SynthScene& Tiny() {
  static const testing::SynthScene scene = testing::MakeSynthScene("job", "tiny", 11);
  return scene;
}
const fs::path& TinyScene() { return Tiny().dir; }
const fs::path& InitDsm() { return Tiny().init_dsm; }

TileJobOptions Options(const std::string& out_name, int iterations) {
  TileJobOptions o;
  o.dataset = TinyScene();
  o.out = fs::temp_directory_path() / (out_name + "_" + std::to_string(::getpid()));
  fs::remove_all(o.out);
  o.config.initialise.dsm = InitDsm().string();
  o.config.optimise.iterations = iterations;
  o.config.optimise.densification.every = 20;
  o.config.optimise.densification.start = 20;
  o.config.optimise.densification.stop = std::max(20, iterations / 2);
  o.config.job.checkpoint_every = 20;
  o.config.refine.enabled = false;  // the refine stage has its own tests (tests/jobs/refine_stage_test.cc)
  return o;
}

// A copy of the tiny scene whose images are rewritten as `type` with their pixels times `scale`, their RPCs and
// georeference, their metadata items (sun, time) only when `keep_metadata`, and only their first band when
// `single_band` (a panchromatic delivery).
fs::path CopyTinyScene(const std::string& name, io::SampleType type, bool keep_metadata, float scale = 1.0f,
                       bool single_band = false) {
  const fs::path copy = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(copy);
  fs::copy(TinyScene(), copy, fs::copy_options::recursive);
  for (const auto& e : fs::directory_iterator(copy)) {
    const std::string file = e.path().filename().string();
    if (file.size() < 8 || file.substr(file.size() - 8) != "_RGB.tif") continue;
    io::RasterFile f(e.path());
    io::GeoTiffOptions g;
    g.type = type;
    g.rpc = f.ReadRpc();
    g.georeference = f.georeference();
    if (keep_metadata) g.metadata = f.Metadata();
    io::Image pixels = f.Read();
    if (single_band) pixels.data.resize(std::size_t(pixels.width) * pixels.height), pixels.bands = 1;
    for (float& v : pixels.data) v *= scale;
    io::WriteGeoTiff(e.path(), pixels, g);
  }
  return copy;
}

// The warnings logged while it lives (a sink added to the default logger).
class Warnings {
 public:
  Warnings() : sink_(std::make_shared<spdlog::sinks::ostream_sink_mt>(out_)) {
    sink_->set_level(spdlog::level::warn);
    spdlog::default_logger()->sinks().push_back(sink_);
  }
  ~Warnings() {
    auto& sinks = spdlog::default_logger()->sinks();
    sinks.erase(std::remove(sinks.begin(), sinks.end(), sink_), sinks.end());
  }
  Warnings(const Warnings&) = delete;
  Warnings& operator=(const Warnings&) = delete;
  std::string str() const { return out_.str(); }

 private:
  std::ostringstream out_;
  std::shared_ptr<spdlog::sinks::ostream_sink_mt> sink_;
};

// Two jobs' exported models are bit for bit the same (centres, opacities, an image's gains).
void ExpectSameModel(const fs::path& a_path, const fs::path& b_path) {
  const io::StoredModel a = io::ReadModelHdf5(a_path);
  const io::StoredModel b = io::ReadModelHdf5(b_path);
  ASSERT_EQ(a.surfels.size(), b.surfels.size());
  EXPECT_TRUE(a.surfels.means_in_tile == b.surfels.means_in_tile);
  EXPECT_TRUE(a.surfels.opacity_logits == b.surfels.opacity_logits);
  EXPECT_TRUE(a.radiometry[3].gain == b.radiometry[3].gain);
}

std::string Message(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

TEST(TileJob, ShortRunLowersTheDsmErrorBelowTheInitialDsm) {
  TileJobOptions o = Options("satsplat_job_e2e", 100);
  const TileJobResult r = RunTileJob(o);
  ASSERT_TRUE(r.complete);
  const auto m = nlohmann::json::parse(ReadTextFile(r.metrics_json));
  const double after = m["mae_reg_m"], before = m["init_mae_reg_m"], model0 = m["initial_model_mae_reg_m"];
  std::cerr << "MAE_reg: initial DSM " << before << " m, initial surfels " << model0 << " m, exported " << after
            << " m\n";
  // The check: the exported DSM beats the initial DSM with a margin. (Most of that gain comes from the
  // surfel model itself, which fills the holes and cuts the smeared facades; see docs/benchmarks.md.)
  EXPECT_LT(after, before - 0.05);
  // A short run must not wreck the geometry it starts from.
  EXPECT_LT(after, model0 + 0.1);
  EXPECT_GT(m["psnr_after_db"].get<double>(), m["psnr_before_db"].get<double>());
  // The init DSM's holes are filled before sampling (initialise.fill_holes), so the surfels' DSM covers more of
  // the truth than the init DSM itself, whose holes stay nodata.
  EXPECT_GT(m["dsm_eval"]["initial_model"]["scored_pixels"].get<std::int64_t>(),
            m["dsm_eval"]["initial_dsm"]["scored_pixels"].get<std::int64_t>());
  // The synthetic scene's monocular depth maps drive the depth prior in every view.
  EXPECT_EQ(m["depth_prior"].get<std::string>().rfind("12 of 12 views with depth maps", 0), 0u)
      << m["depth_prior"];
  // Ground candidates (initialise.ground_candidates): flat surfels at the candidates' opacity under steep raised
  // cells, the DSM's surfels over them at the upper opacity; the rest at the DSM's.
  {
    const io::StoredModel init = io::ReadModelHdf5(o.out / "initialise" / "model.h5");
    int candidates = 0, upper = 0;
    for (int i = 0; i < init.surfels.size(); ++i) {
      const double a = 1 / (1 + std::exp(-double(init.surfels.opacity_logits(i))));
      candidates += std::abs(a - o.config.initialise.ground_candidate_opacity) < 1e-4 ? 1 : 0;
      upper += std::abs(a - o.config.initialise.ground_upper_opacity) < 1e-4 ? 1 : 0;
    }
    EXPECT_GT(candidates, 100);
    EXPECT_GT(upper, candidates);  // steep cells carry several DSM samples each
    EXPECT_LT(candidates + upper, init.surfels.size() / 2);
  }
  // The exported DSM's holes are filled (export.fill_holes) and flagged in its mask layer; every MAE comes with
  // its completeness and the fraction of the truth it scored, and the filled DSM scores all of it.
  EXPECT_TRUE(fs::exists(o.out / "dsm_mask.tif"));
  EXPECT_TRUE(fs::exists(o.out / "initialise" / "dsm_mask.tif"));
  EXPECT_GT(m["dsm_measured_fraction"].get<double>(), 0.5);
  EXPECT_LE(m["dsm_measured_fraction"].get<double>(), 1.0);
  for (const std::string prefix : {"", "init_", "initial_model_"}) {
    EXPECT_GT(m[prefix + "completeness"].get<double>(), 0.0) << prefix;
    EXPECT_LE(m[prefix + "completeness"].get<double>(), 1.0) << prefix;
    EXPECT_GT(m[prefix + "scored_fraction"].get<double>(), 0.0) << prefix;
  }
  EXPECT_GT(m["scored_fraction"].get<double>(), 0.9);
  io::RasterFile dsm(r.dsm);
  EXPECT_EQ(dsm.georeference()->epsg, 32617);
  EXPECT_EQ(dsm.width(), 128);
  EXPECT_TRUE(fs::exists(r.model_ply));
  const io::StoredModel model = io::ReadModelHdf5(r.model_h5);
  EXPECT_EQ(model.image_names.size(), 12u);
  EXPECT_TRUE(fs::exists(o.out / "renders" / "SYN_011_001_RGB.png"));
  // The image each render is compared with, as the job read it, and the report that pairs them.
  const io::RasterFile view(o.out / "views" / "SYN_011_001_RGB.png");
  EXPECT_EQ(view.width(), io::RasterFile(o.out / "renders" / "SYN_011_001_RGB.png").width());
  EXPECT_EQ(io::RasterFile(o.out / "masks" / "SYN_011_001_RGB.png").width(), view.width());
  EXPECT_EQ(r.report, o.out / "report" / "index.html");
  EXPECT_TRUE(fs::exists(r.report));
  EXPECT_TRUE(fs::exists(o.out / "report" / "view_SYN_011_001_RGB.png"));
  EXPECT_TRUE(fs::exists(o.out / "report" / "final_error.png")) << "the truth's error map";
  EXPECT_TRUE(fs::exists(m["truth"]["dsm"].get<std::string>()));
  EXPECT_TRUE(fs::exists(m["init_dsm"].get<std::string>()));
}

// A run stopped after 40 iterations and rerun resumes from its checkpoint and ends as the uninterrupted run.
TEST(TileJob, StoppedAndResumedRunMatchesAnUninterruptedOne) {
  TileJobOptions full = Options("satsplat_job_full", 60);
  full.config.exports.renders = false;
  RunTileJob(full);
  TileJobOptions part = Options("satsplat_job_part", 60);
  part.config.exports.renders = false;
  part.stop_after_iterations = 40;
  const TileJobResult first = RunTileJob(part);
  EXPECT_FALSE(first.complete);
  EXPECT_TRUE(fs::exists(part.out / "optimise" / "checkpoint.h5"));
  EXPECT_FALSE(fs::exists(part.out / "metrics.json"));
  part.stop_after_iterations = -1;
  // Resumed under other compute keys (where it runs, not what it computes): the same job, from its checkpoint.
  part.config.compute.backend = "cpu";
  part.config.compute.gpu_memory_gb = 8;
  const TileJobResult second = RunTileJob(part);
  ASSERT_TRUE(second.complete);
  ExpectSameModel(full.out / "model.h5", part.out / "model.h5");
}

// SIGTERM in the middle of the optimise stage (as Slurm sends at the time limit): the stage writes a checkpoint at
// the iteration it reached, the job reports itself interrupted, and the rerun resumes from that iteration and
// ends bit for bit as the uninterrupted run (past the densification window, where every resume is exact).
TEST(TileJob, SigtermCheckpointsAtTheNextStepAndTheRerunMatchesAnUninterruptedRun) {
  TileJobOptions full = Options("satsplat_job_sig_full", 60);
  full.config.exports.renders = false;
  ASSERT_TRUE(RunTileJob(full).complete);
  TileJobOptions part = Options("satsplat_job_sig_part", 60);
  part.config.exports.renders = false;
  constexpr int kSignalAt = 45;  // not a checkpoint iteration (job.checkpoint_every = 20)
  part.on_step = [](const optim::StepStats& s, int) {
    if (s.iteration + 1 == kSignalAt) std::raise(SIGTERM);
  };
  ClearInterrupt();  // installs the handlers, as the commands do
  const TileJobResult first = RunTileJob(part);
  EXPECT_TRUE(InterruptRequested());
  EXPECT_FALSE(first.complete);
  EXPECT_TRUE(first.interrupted);
  EXPECT_FALSE(fs::exists(part.out / "metrics.json"));
  EXPECT_EQ(ReadCheckpoint(part.out / "optimise" / "checkpoint.h5").iteration, kSignalAt);
  ClearInterrupt();
  part.on_step = nullptr;
  const TileJobResult second = RunTileJob(part);
  ASSERT_TRUE(second.complete);
  EXPECT_FALSE(second.interrupted);
  ExpectSameModel(full.out / "model.h5", part.out / "model.h5");
}

// A corrupt last checkpoint falls back to the one before it (kept until the last one read back): the resumed run
// still matches the uninterrupted one bit for bit.
TEST(TileJob, ACorruptCheckpointFallsBackToThePreviousOne) {
  TileJobOptions full = Options("satsplat_job_ckpt_full", 40);
  full.config.exports.renders = false;
  RunTileJob(full);
  TileJobOptions part = Options("satsplat_job_ckpt_part", 40);
  part.config.exports.renders = false;
  part.stop_after_iterations = 30;  // a checkpoint at 20, then the stop's at 30
  RunTileJob(part);
  const fs::path last = part.out / "optimise" / "checkpoint.h5";
  ASSERT_TRUE(fs::exists(part.out / "optimise" / "checkpoint.prev.h5"));
  fs::resize_file(last, fs::file_size(last) / 2);
  part.stop_after_iterations = -1;
  ASSERT_TRUE(RunTileJob(part).complete);
  const io::StoredModel a = io::ReadModelHdf5(full.out / "model.h5");
  const io::StoredModel b = io::ReadModelHdf5(part.out / "model.h5");
  ASSERT_EQ(a.surfels.size(), b.surfels.size());
  EXPECT_TRUE(a.surfels.means_in_tile == b.surfels.means_in_tile);
  EXPECT_TRUE(a.surfels.opacity_logits == b.surfels.opacity_logits);
}

// A resume that fell back to the previous checkpoint keeps it through the next save: the corrupt last one is not
// rotated over it, so a fault in the new last one still has a good checkpoint to fall back to.
TEST(TileJob, AResumeFromThePreviousCheckpointKeepsItThroughTheNextSave) {
  TileJobOptions o = Options("satsplat_job_ckpt_keep", 40);
  o.config.exports.renders = false;
  o.stop_after_iterations = 30;  // a checkpoint at 20, then the stop's at 30
  RunTileJob(o);
  const fs::path last = o.out / "optimise" / "checkpoint.h5", previous = o.out / "optimise" / "checkpoint.prev.h5";
  ASSERT_EQ(ReadCheckpoint(previous).iteration, 20);
  fs::resize_file(last, fs::file_size(last) / 2);
  o.stop_after_iterations = 5;  // resumes at 20, stops at 25: one save
  EXPECT_FALSE(RunTileJob(o).complete);
  EXPECT_EQ(ReadCheckpoint(last).iteration, 25);
  EXPECT_EQ(ReadCheckpoint(previous).iteration, 20);
}

// No checkpoint reads back: the stage starts from its beginning with a warning naming both, runs every iteration
// and completes; the corrupt files are not kept as a fallback.
TEST(TileJob, WhenNoCheckpointReadsBackTheStageRestartsWithAWarning) {
  TileJobOptions o = Options("satsplat_job_ckpt_none", 40);
  o.config.exports.renders = false;
  o.stop_after_iterations = 30;
  RunTileJob(o);
  const fs::path last = o.out / "optimise" / "checkpoint.h5", previous = o.out / "optimise" / "checkpoint.prev.h5";
  ASSERT_TRUE(fs::exists(previous));
  fs::resize_file(last, fs::file_size(last) / 2);
  fs::resize_file(previous, fs::file_size(previous) / 3);
  o.stop_after_iterations = -1;
  int steps = 0;
  o.on_step = [&steps](const optim::StepStats&, int) { ++steps; };
  const Warnings warnings;
  ASSERT_TRUE(RunTileJob(o).complete);
  EXPECT_EQ(steps, 40);
  const std::string w = warnings.str();
  EXPECT_NE(w.find("optimise: no checkpoint reads back (" + last.string() + ", " + previous.string() +
                   "); the stage starts from its beginning"),
            std::string::npos)
      << w;
  for (const fs::path& p : {last, previous}) {
    if (fs::exists(p)) {
      EXPECT_NO_THROW(ReadCheckpoint(p)) << p;
    }
  }
}

// A stage from outside the built-in table: keeps every second surfel of the latest model. Registered at run
// time and listed in job.stages between optimise and export, it runs with no change to the runner or to export,
// and export writes its model.
class HalveSurfelsStage : public Stage {
 public:
  std::string name() const override { return "halve"; }
  StageIo io(const JobContext&) const override {
    StageIo io;
    io.reads_model = true;
    io.outputs = {"halve/model.h5"};
    io.model = "halve/model.h5";
    return io;
  }
  std::vector<std::string> option_keys() const override { return {}; }
  StageStatus Run(JobContext& ctx) override {
    io::StoredModel m = io::ReadModelHdf5(ctx.LatestModel().model);
    std::vector<int> keep;
    for (int i = 0; i < m.surfels.size(); i += 2) keep.push_back(i);
    m.surfels = optim::SelectSurfels(m.surfels, keep);
    fs::create_directories(ctx.Out("halve"));
    io::WriteModelHdf5(ctx.Out("halve/model.h5"), m);
    ++runs;
    return StageStatus::kDone;
  }
  static inline int runs = 0;
};

TEST(TileJob, AStageRegisteredOutsideTheTableRunsBetweenOptimiseAndExport) {
  RegisterStage(
      {"halve", "keeps every second surfel (test)", [] { return std::make_unique<HalveSurfelsStage>(); }});
  TileJobOptions o = Options("satsplat_job_extra_stage", 10);
  o.config.exports.renders = false;
  o.config.Set("job.stages=\"views,initialise,optimise,halve,export\"");
  const TileJobResult r = RunTileJob(o);
  ASSERT_TRUE(r.complete);
  EXPECT_EQ(HalveSurfelsStage::runs, 1);
  const io::StoredModel optimised = io::ReadModelHdf5(o.out / "optimise" / "model.h5");
  const io::StoredModel exported = io::ReadModelHdf5(r.model_h5);
  EXPECT_EQ(exported.surfels.size(), (optimised.surfels.size() + 1) / 2);
  EXPECT_TRUE(exported.surfels.means_in_tile.row(1) == optimised.surfels.means_in_tile.row(2));
  const auto m = nlohmann::json::parse(ReadTextFile(r.metrics_json));
  EXPECT_EQ(m["surfels"].get<int>(), exported.surfels.size());
  const auto records = nlohmann::json::parse(ReadTextFile(o.out / "stages.json"));
  std::vector<std::string> order;
  for (const auto& s : records["stages"]) order.push_back(s["name"]);
  EXPECT_EQ(order, (std::vector<std::string>{"views", "initialise", "optimise", "halve", "export"}));
  // A rerun finds every stage complete.
  RunTileJob(o);
  EXPECT_EQ(HalveSurfelsStage::runs, 1);
  // A truncated export output is redone, the stages before it are not.
  fs::resize_file(r.model_h5, fs::file_size(r.model_h5) / 2);
  RunTileJob(o);
  EXPECT_EQ(HalveSurfelsStage::runs, 1);
  EXPECT_EQ(io::ReadModelHdf5(r.model_h5).surfels.size(), exported.surfels.size());
  // So is a truncated DSM (a resume never trusts an output that does not read back).
  const auto dsm_bytes = fs::file_size(r.dsm);
  fs::resize_file(r.dsm, dsm_bytes / 3);
  RunTileJob(o);
  EXPECT_EQ(fs::file_size(r.dsm), dsm_bytes);
  EXPECT_NO_THROW(io::RasterFile(r.dsm).CheckReadable());
  EXPECT_EQ(HalveSurfelsStage::runs, 1);
}

// The images test.txt names are held out: not trained on (nor matched by stereo), rendered at the end with the
// training images' mean radiometry and scored into metrics.json's heldout block and the report.
TEST(TileJob, TestListImagesAreHeldOutRenderedAndScored) {
  const fs::path copy = fs::temp_directory_path() / ("satsplat_job_heldout_scene_" + std::to_string(::getpid()));
  fs::remove_all(copy);
  fs::copy(TinyScene(), copy, fs::copy_options::recursive);
  const std::string held = "SYN_011_003_RGB";
  WriteTextAtomically(copy / "test.txt", held + ".tif\n");
  TileJobOptions o = Options("satsplat_job_heldout", 5);
  o.dataset = copy;
  const TileJobResult r = RunTileJob(o);
  ASSERT_TRUE(r.complete);
  const io::StoredModel model = io::ReadModelHdf5(r.model_h5);
  EXPECT_EQ(model.image_names.size(), 11u);
  EXPECT_EQ(std::count(model.image_names.begin(), model.image_names.end(), held), 0);
  const auto views = nlohmann::json::parse(ReadTextFile(o.out / "views.json"));
  EXPECT_EQ(views["heldout"], nlohmann::json::array({held}));
  for (const auto& v : views["views"]) EXPECT_NE(v["name"], held);
  EXPECT_FALSE(fs::exists(o.out / "renders" / (held + ".png")));
  const auto m = nlohmann::json::parse(ReadTextFile(r.metrics_json));
  ASSERT_TRUE(m.contains("heldout")) << m.dump();
  ASSERT_EQ(m["heldout"]["images"].size(), 1u);
  const auto& s = m["heldout"]["images"][0];
  EXPECT_EQ(s["name"], held + ".png");
  // A short run on the true surface's DSM: the held-out view resembles its image, more so after histogram
  // matching (which removes the unknown radiometry's global difference).
  EXPECT_GT(s["psnr_db"].get<double>(), 10.0);
  EXPECT_GE(s["psnr_hist_db"].get<double>(), s["psnr_db"].get<double>() - 0.5);
  EXPECT_GT(s["ssim"].get<double>(), 0.0);
  EXPECT_LE(s["ssim"].get<double>(), 1.0);
  for (const char* dir : {"renders", "views", "masks"})
    EXPECT_TRUE(fs::exists(o.out / "heldout" / dir / (held + ".png"))) << dir;
  const std::string html = ReadTextFile(r.report);
  EXPECT_NE(html.find("held-out render vs image"), std::string::npos);
  EXPECT_TRUE(fs::exists(o.out / "report" / ("heldout_render_" + held + ".png")));
}

// A start that failed before any stage wrote a model does not own its folder: the retry with a corrected
// configuration runs there.
TEST(TileJob, AFailedStartDoesNotClaimTheFolder) {
  TileJobOptions o = Options("satsplat_job_failed_start", 5);
  const fs::path missing = o.out.parent_path() / "satsplat_no_such_dsm.tif";
  o.config.initialise.dsm = missing.string();
  EXPECT_NE(Message([&] { RunTileJob(o); }).find(missing.string()), std::string::npos);
  EXPECT_TRUE(fs::exists(o.out / "job.toml"));
  o.config.initialise.dsm = InitDsm().string();
  o.config.exports.renders = false;
  EXPECT_TRUE(RunTileJob(o).complete);
}

// --restart discards the folder's job, its checkpoint included: the result is that of a fresh run, not a resume
// from the other configuration's state.
TEST(TileJob, RestartDiscardsTheEarlierJobAndItsCheckpoint) {
  TileJobOptions o = Options("satsplat_job_restart", 30);
  o.config.exports.renders = false;
  o.stop_after_iterations = 10;
  RunTileJob(o);
  ASSERT_TRUE(fs::exists(o.out / "optimise" / "checkpoint.h5"));
  o.stop_after_iterations = -1;
  o.config.optimise.iterations = 20;
  EXPECT_NE(Message([&] { RunTileJob(o); }).find("--restart to discard that job"), std::string::npos);
  o.restart = true;
  ASSERT_TRUE(RunTileJob(o).complete);
  TileJobOptions fresh = Options("satsplat_job_restart_fresh", 20);
  fresh.config.exports.renders = false;
  RunTileJob(fresh);
  const io::StoredModel a = io::ReadModelHdf5(o.out / "model.h5");
  const io::StoredModel b = io::ReadModelHdf5(fresh.out / "model.h5");
  ASSERT_EQ(a.surfels.size(), b.surfels.size());
  EXPECT_TRUE(a.surfels.means_in_tile == b.surfels.means_in_tile);
}

// Images without sun angles or acquisition time (as real crops often come): an error naming the image while the
// shadows need the sun; with optimise.shadows = false the job runs, in the same folder.
TEST(TileJob, ImagesWithoutSunRunWithTheShadowsOff) {
  const fs::path copy = CopyTinyScene("satsplat_job_no_sun_scene", io::SampleType::kByte, /*keep_metadata=*/false);
  TileJobOptions o = Options("satsplat_job_no_sun", 5);
  o.dataset = copy;
  o.config.exports.renders = false;
  const std::string m = Message([&] { RunTileJob(o); });
  EXPECT_NE(m.find("has neither sun angles nor an acquisition time"), std::string::npos) << m;
  EXPECT_NE(m.find("optimise.shadows=false"), std::string::npos) << m;
  o.config.optimise.shadows = false;
  EXPECT_TRUE(RunTileJob(o).complete);
}

// Images without depth maps of their own get them from the depth worker (depth.worker), one request per view
// for the view's window, in satsplat's convention (the fake worker's disparity, the picture's red, reversed);
// a rerun keeps them without a request; a worker that cannot start is one clear error.
TEST(TileJob, TheDepthWorkerGivesTheViewsWithoutMapsTheirDepthAndARerunKeepsThem) {
  const fs::path copy = CopyTinyScene("satsplat_job_depth_scene", io::SampleType::kByte, /*keep_metadata=*/true);
  fs::remove_all(copy / "depth");
  TileJobOptions o = Options("satsplat_job_depth_worker", 5);
  o.dataset = copy;
  o.config.exports.renders = false;
  o.config.depth.worker = std::string(FAKE_WORKER_EXE) + " good";
  ASSERT_TRUE(RunTileJob(o).complete);
  const json views = json::parse(ReadTextFile(o.out / "views.json"));
  std::map<std::string, fs::file_time_type> written;
  for (const json& v : views.at("views")) {
    const std::string name = v.at("name");
    EXPECT_TRUE(v.at("depth_map").get<bool>()) << name;
    const fs::path map_path = o.out / "depth" / (name + ".tif");
    const json record = json::parse(ReadTextFile(o.out / "depth" / (name + ".json")));
    const std::vector<int> win = record.at("window").get<std::vector<int>>();
    ASSERT_EQ(win.size(), 4u);
    EXPECT_EQ(win[2], v.at("width").get<int>());
    EXPECT_EQ(win[3], v.at("height").get<int>());
    const io::Image depth = io::RasterFile(map_path).Read();
    const io::Image picture =
        io::ReadVisibleWindow(io::RasterFile(copy / (name + ".tif")), win[0], win[1], win[2], win[3]);
    ASSERT_EQ(depth.width, win[2]);
    ASSERT_EQ(depth.height, win[3]);
    const float top = *std::max_element(picture.data.begin(), picture.data.begin() + depth.data.size());
    for (std::size_t k = 0; k < depth.data.size(); k += 97) ASSERT_FLOAT_EQ(depth.data[k], top - picture.data[k]);
    written[name] = fs::last_write_time(map_path);
  }
  ASSERT_FALSE(written.empty());
  // The rerun reads the kept maps: none is written again.
  ASSERT_TRUE(RunTileJob(o).complete);
  for (const auto& [name, time] : written) {
    EXPECT_EQ(fs::last_write_time(o.out / "depth" / (name + ".tif")), time) << name << " was asked for again";
  }
  o.config.depth.worker = (copy / "no-such-worker").string();
  o.restart = true;
  const std::string m = Message([&] { RunTileJob(o); });
  EXPECT_NE(m.find("the depth worker (depth.worker = "), std::string::npos) << m;
  EXPECT_NE(m.find("no-such-worker"), std::string::npos) << m;
}

// A delivery as Pleiades and WorldView crops often come: 16-bit, one band, RPC tags and no sun or time. Stereo
// makes the DSM from such images; the shadows then ask for the sun, naming the image, and run without them.
TEST(TileJob, SixteenBitSingleBandImagesWithoutSunRunFromTheImagesAlone) {
  const fs::path copy = CopyTinyScene("satsplat_job_pan_scene", io::SampleType::kUInt16, /*keep_metadata=*/false,
                                      37.0f, /*single_band=*/true);
  TileJobOptions o = Options("satsplat_job_pan", 5);
  o.dataset = copy;
  o.config.initialise.dsm.clear();
  o.config.exports.renders = false;
  const std::string m = Message([&] { RunTileJob(o); });
  EXPECT_NE(m.find("has neither sun angles nor an acquisition time"), std::string::npos) << m;
  ASSERT_TRUE(fs::exists(o.out / "stereo" / "dsm.tif"));  // stereo needs no sun
  const auto dsm_time = fs::last_write_time(o.out / "stereo" / "dsm.tif");
  o.config.optimise.shadows = false;
  ASSERT_TRUE(RunTileJob(o).complete);
  EXPECT_EQ(fs::last_write_time(o.out / "stereo" / "dsm.tif"), dsm_time);  // kept: its configuration is the same
  const auto metrics = nlohmann::json::parse(ReadTextFile(o.out / "metrics.json"));
  EXPECT_LT(metrics["init_mae_reg_m"].get<double>(), 2.0);
}

// Refused before any stage runs: the stereo stage, first, would otherwise make its DSM from the images left.
// Images whose files carry no sun run with the shadows on when the dataset's sidecar (satsplat_metadata.json,
// docs/formats.md) gives their sun angles: every view gets the sun it would have had from its own metadata.
TEST(TileJob, ASidecarGivesTheSunToImagesWithoutIt) {
  const fs::path copy =
      CopyTinyScene("satsplat_job_sidecar_scene", io::SampleType::kByte, /*keep_metadata=*/false);
  nlohmann::json images = nlohmann::json::object();
  for (const io::SatImage& im : io::ReadDataset(TinyScene()).images) {
    ASSERT_TRUE(im.sun_azimuth_deg && im.sun_elevation_deg) << im.name;
    images[im.name] = {{"sun_azimuth_deg", *im.sun_azimuth_deg}, {"sun_elevation_deg", *im.sun_elevation_deg}};
  }
  TileJobOptions with_sidecar = Options("satsplat_job_sidecar", 0);
  with_sidecar.dataset = copy;
  with_sidecar.config.exports.renders = false;
  ASSERT_TRUE(with_sidecar.config.optimise.shadows);
  EXPECT_NE(Message([&] { RunTileJob(with_sidecar); }).find("has neither sun angles nor an acquisition time"),
            std::string::npos);
  WriteTextAtomically(
      copy / "satsplat_metadata.json",
      nlohmann::json{{"format", "satsplat-image-metadata"}, {"version", 1}, {"images", images}}.dump());
  ASSERT_TRUE(RunTileJob(with_sidecar).complete);
  TileJobOptions own = Options("satsplat_job_sidecar_own", 0);
  own.config.exports.renders = false;
  ASSERT_TRUE(RunTileJob(own).complete);
  const auto a = nlohmann::json::parse(ReadTextFile(with_sidecar.out / "views.json"))["views"];
  const auto b = nlohmann::json::parse(ReadTextFile(own.out / "views.json"))["views"];
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i]["name"], b[i]["name"]);
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(a[i]["sun_dir_in_tile"][k].get<double>(), b[i]["sun_dir_in_tile"][k].get<double>(), 1e-12)
          << a[i]["name"];
    }
  }
}

// Pixels without data (a delivery's black fill under nodata 0, here the left half of one image) are left out of
// the losses and the scores: that view's mask is 0 wherever the fill lies in it and the same as the unfilled
// job's mask elsewhere.
TEST(TileJob, PixelsWithoutDataAreLeftOutOfTheLosses) {
  const std::string name = "SYN_011_001_RGB";
  const fs::path copy = CopyTinyScene("satsplat_job_nodata_scene", io::SampleType::kByte, /*keep_metadata=*/true);
  {
    io::RasterFile f(copy / (name + ".tif"));
    io::GeoTiffOptions g;
    g.type = io::SampleType::kByte;
    g.rpc = f.ReadRpc();
    g.georeference = f.georeference();
    g.metadata = f.Metadata();
    g.nodata = 0.0;
    io::Image pixels = f.Read();
    for (int b = 0; b < pixels.bands; ++b)
      for (int r = 0; r < pixels.height; ++r)
        for (int c = 0; c < pixels.width / 2; ++c) pixels.at(b, r, c) = 0.0f;
    io::WriteGeoTiff(copy / (name + ".tif"), pixels, g);
  }
  TileJobOptions filled = Options("satsplat_job_nodata", 5);
  filled.dataset = copy;
  TileJobOptions plain = Options("satsplat_job_nodata_plain", 5);
  plain.dataset = CopyTinyScene("satsplat_job_nodata_plain_scene", io::SampleType::kByte, /*keep_metadata=*/true);
  ASSERT_TRUE(RunTileJob(filled).complete);
  ASSERT_TRUE(RunTileJob(plain).complete);
  const io::Image mask = io::RasterFile(filled.out / "masks" / (name + ".png")).Read();
  const io::Image plain_mask = io::RasterFile(plain.out / "masks" / (name + ".png")).Read();
  const io::Image view = io::RasterFile(filled.out / "views" / (name + ".png")).Read();
  ASSERT_EQ(mask.width, plain_mask.width);
  ASSERT_EQ(mask.height, plain_mask.height);
  int left_out = 0, kept = 0;
  for (int r = 0; r < mask.height; ++r)
    for (int c = 0; c < mask.width; ++c) {
      const bool fill = view.at(0, r, c) == 0 && view.at(1, r, c) == 0 && view.at(2, r, c) == 0;
      if (plain_mask.at(0, r, c) > 0 && mask.at(0, r, c) == 0) {
        EXPECT_TRUE(fill) << "a pixel with data left out at " << r << ", " << c;
        ++left_out;
      } else if (!fill) {
        EXPECT_EQ(mask.at(0, r, c), plain_mask.at(0, r, c)) << r << ", " << c;
        kept += mask.at(0, r, c) > 0;
      }
    }
  EXPECT_GT(left_out, mask.width * mask.height / 10) << "the fill covers part of the tile's pixels";
  EXPECT_GT(kept, mask.width * mask.height / 10);
}

TEST(TileJobBadInput, AnImageTheDatasetLacks) {
  TileJobOptions o = Options("satsplat_job_missing_image", 5);
  o.config.initialise.dsm.clear();  // the stereo stage runs
  o.images = {"SYN_011_001_RGB", "SYN_011_002_RGB", "SYN_011_099_RGB"};
  std::string m = Message([&] { RunTileJob(o); });
  EXPECT_NE(m.find(TinyScene().string() + ": has no image 'SYN_011_099_RGB', which the job was told to use"),
            std::string::npos)
      << m;
  EXPECT_FALSE(fs::exists(o.out / "stereo")) << "the stereo stage ran";
  EXPECT_FALSE(fs::exists(o.out / "stages.json"));
  o.images.push_back("SYN_011_098_RGB");
  m = Message([&] { RunTileJob(o); });
  EXPECT_NE(m.find(": has no images 'SYN_011_099_RGB', 'SYN_011_098_RGB', which"), std::string::npos) << m;
}

// 16-bit deliveries: each view's window is stretched by its own white point, so the training views look like the
// 8-bit ones (the initial PSNR stays close; with an 8-bit white of 255 every pixel would saturate).
TEST(TileJob, SixteenBitImagesAreStretchedByTheirWindow) {
  // DNs up to about 9,400, as an 11-bit sensor's.
  const fs::path copy = CopyTinyScene("satsplat_job_16bit_scene", io::SampleType::kUInt16, true, 37.0f);
  TileJobOptions eight = Options("satsplat_job_8bit", 0);
  eight.config.exports.renders = false;
  TileJobOptions sixteen = Options("satsplat_job_16bit", 0);
  sixteen.dataset = copy;
  sixteen.config.exports.renders = false;
  const auto a = nlohmann::json::parse(ReadTextFile(RunTileJob(eight).metrics_json));
  const auto b = nlohmann::json::parse(ReadTextFile(RunTileJob(sixteen).metrics_json));
  EXPECT_NEAR(b["psnr_before_db"].get<double>(), a["psnr_before_db"].get<double>(), 3.0);
}

// A delivery as large as real ones (60,000 x 60,000 RGB; sparse on disk: only the scene's pixels are written,
// at their place) goes through the views stage: only the tile's window is read (as a whole image it would need
// 41 GiB and end in std::bad_alloc or the budget's refusal). No optimisation: the job reads the views and exports.
TEST(TileJob, ADeliverySizedImageIsReadByItsWindowOnly) {
  const fs::path copy = fs::temp_directory_path() / ("satsplat_job_huge_scene_" + std::to_string(::getpid()));
  fs::remove_all(copy);
  fs::copy(TinyScene(), copy, fs::copy_options::recursive);
  fs::path huge;
  for (const auto& e : fs::directory_iterator(copy)) {
    const std::string file = e.path().filename().string();
    if (file.size() >= 8 && file.substr(file.size() - 8) == "_RGB.tif") huge = e.path();
  }
  ASSERT_FALSE(huge.empty());
  const fs::path small = huge.string() + ".small.tif";
  fs::rename(huge, small);
  testing::WriteSparseCopy(small, huge, 60000, 60000);
  fs::remove(small);
  // Its depth map has the small image's size, which the dataset would refuse: leave it out (others keep theirs).
  fs::remove(copy / "depth" / huge.filename());
  EXPECT_EQ(io::RasterFile(huge).width(), 60000);
  TileJobOptions o = Options("satsplat_job_huge", 0);
  o.dataset = copy;
  o.config.exports.renders = false;
  const TileJobResult r = RunTileJob(o);
  EXPECT_TRUE(r.complete);
  const auto views = nlohmann::json::parse(ReadTextFile(o.out / "views.json"));
  EXPECT_EQ(views["views"].size(), 12u) << views.dump(2).substr(0, 400);
}

TEST(TileJobBadInput, InitDsmInAnotherCrs) {
  TileJobOptions o = Options("satsplat_job_crs", 5);
  io::RasterFile f(InitDsm());
  io::GeoTiffOptions g;
  g.georeference = f.georeference();
  g.nodata = f.nodata();
  g.georeference->epsg = 32618;
  g.georeference->wkt.clear();
  const fs::path moved = o.out.parent_path() / "satsplat_dsm_18n.tif";
  io::WriteGeoTiff(moved, f.Read(), g);
  o.config.initialise.dsm = moved.string();
  const std::string m = Message([&] { RunTileJob(o); });
  EXPECT_NE(m.find(moved.string()), std::string::npos) << m;
  // Both zones named, not only "does not cover".
  EXPECT_NE(m.find("the DSM is in UTM zone 18N (EPSG:32618), the images lie in zone 17N (EPSG:32617)"),
            std::string::npos)
      << m;
  g.georeference->epsg = 4326;
  io::WriteGeoTiff(moved, f.Read(), g);
  EXPECT_NE(Message([&] { RunTileJob(o); }).find("must be in a WGS 84 UTM zone"), std::string::npos);
}

TEST(TileJobBadInput, InitDsmWithImplausibleHeights) {
  TileJobOptions o = Options("satsplat_job_huge_dsm", 5);
  io::RasterFile f(InitDsm());
  io::GeoTiffOptions g;
  g.georeference = f.georeference();
  g.nodata = f.nodata();
  io::Image heights = f.Read();
  heights.at(0, 3, 3) = 1e30f;
  heights.at(0, 4, 4) = -1e30f;
  const fs::path huge = o.out.parent_path() / "satsplat_dsm_huge.tif";
  io::WriteGeoTiff(huge, heights, g);
  o.config.initialise.dsm = huge.string();
  const std::string m = Message([&] { RunTileJob(o); });
  EXPECT_EQ(m.rfind(huge.string() + ": holds heights from", 0), 0u) << m;
  EXPECT_NE(m.find("outside the plausible range for the Earth"), std::string::npos) << m;
}

TEST(TileJobBadInput, InitDsmNotCoveringTheImages) {
  TileJobOptions o = Options("satsplat_job_cover", 5);
  io::RasterFile f(InitDsm());
  io::GeoTiffOptions g;
  g.georeference = f.georeference();
  g.nodata = f.nodata();
  g.georeference->geotransform[0] += 5000.0;  // 5 km east
  const fs::path moved = o.out.parent_path() / "satsplat_dsm_far.tif";
  io::WriteGeoTiff(moved, f.Read(), g);
  o.config.initialise.dsm = moved.string();
  const std::string m = Message([&] { RunTileJob(o); });
  EXPECT_NE(m.find("does not cover"), std::string::npos) << m;
  EXPECT_EQ(m.find("UTM zone"), std::string::npos) << m;  // same zone: no zones named
}

TEST(TileJobBadInput, DepthMapWithoutValues) {
  // A copy of the scene whose first depth map has a NaN where the tile's views look.
  const fs::path copy = fs::temp_directory_path() / ("satsplat_job_nan_depth_scene_" + std::to_string(::getpid()));
  fs::remove_all(copy);
  fs::copy(TinyScene(), copy, fs::copy_options::recursive);
  const fs::path depth = copy / "depth" / "SYN_011_001_RGB.tif";
  io::Image d = io::RasterFile(depth).Read();
  d.at(0, d.height / 2, d.width / 2) = std::nanf("");
  io::WriteGeoTiff(depth, d, io::GeoTiffOptions{});
  TileJobOptions o = Options("satsplat_job_nan_depth", 5);
  o.dataset = copy;
  try {
    RunTileJob(o);
    ADD_FAILURE() << "no error";
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), depth.string()) << e.what();
    EXPECT_NE(std::string(e.what()).find("has no depth at pixel"), std::string::npos) << e.what();
  }
  // Without the prior the maps are not read.
  o = Options("satsplat_job_nan_depth_off", 0);
  o.dataset = copy;
  o.config.optimise.depth_prior = false;
  EXPECT_NO_THROW(RunTileJob(o));
}

TEST(TileJobBadInput, FewerThanTwoImagesAndNoDsm) {
  const fs::path one = fs::temp_directory_path() / ("satsplat_job_one_image_" + std::to_string(::getpid()));
  fs::remove_all(one);
  fs::create_directories(one);
  fs::copy_file(TinyScene() / "SYN_011_001_RGB.tif", one / "SYN_011_001_RGB.tif");
  TileJobOptions o = Options("satsplat_job_one", 5);
  o.dataset = one;
  EXPECT_NE(Message([&] { RunTileJob(o); }).find("at least 2"), std::string::npos);
  o = Options("satsplat_job_nodsm", 5);
  o.config.initialise.dsm.clear();
  o.config.initialise.method = "dsm";
  EXPECT_NE(Message([&] { RunTileJob(o); }).find("must name the initial DSM"), std::string::npos);
  // Stereo from the images needs two that see the tile; the message says how many the tile has.
  o = Options("satsplat_job_one_stereo", 5);
  o.config.initialise.dsm.clear();
  o.images = {"SYN_011_001_RGB"};
  EXPECT_NE(Message([&] { RunTileJob(o); }).find("stereo needs at least 2"), std::string::npos);
  // A pipeline without the stereo stage cannot start from the images.
  o = Options("satsplat_job_no_stereo_stage", 5);
  o.config.initialise.dsm.clear();
  o.config.job.stages = "views,initialise,optimise,export";
  EXPECT_NE(Message([&] { RunTileJob(o); }).find("must start with the stereo stage"), std::string::npos);
}

// The whole pipeline from the images alone: the stereo stage makes the DSM the views and initialise stages read,
// a rerun skips it, and a stereo key's change reruns it and every stage after it.
TEST(TileJob, FromTheImagesAloneTheStereoStageMakesTheInitialDsm) {
  TileJobOptions o = Options("satsplat_job_stereo", 20);
  o.config.initialise.dsm.clear();
  const TileJobResult r = RunTileJob(o);
  ASSERT_TRUE(r.complete);
  for (const char* f : {"stereo/dsm.tif", "stereo/dsm_count.tif", "stereo/dsm.png", "stereo/report.json",
                        "stereo/rpc_corrections.json"}) {
    EXPECT_TRUE(fs::exists(o.out / f)) << f;
  }
  const auto report = nlohmann::json::parse(ReadTextFile(o.out / "stereo" / "report.json"));
  EXPECT_GE(report["pairs"].size(), 1u);
  EXPECT_TRUE(report.contains("step_seconds"));
  // The views stage read the stereo DSM: the tile frame's box is the DSM's extent, on the 0.5 m grid.
  const auto views = nlohmann::json::parse(ReadTextFile(o.out / "views.json"));
  const auto& box = views["box_in_tile"];
  const auto& origin = views["origin_utm_h"];
  for (int k : {0, 1, 3, 4}) {
    const double utm = box[k].get<double>() + origin[k % 3].get<double>();
    EXPECT_NEAR(utm / 0.5, std::round(utm / 0.5), 1e-6) << k;
  }
  const auto m = nlohmann::json::parse(ReadTextFile(r.metrics_json));
  ASSERT_TRUE(m.contains("init_mae_reg_m"));  // the stereo DSM, scored against the truth
  const double stereo = m["init_mae_reg_m"], after = m["mae_reg_m"];
  std::cerr << "MAE_reg: stereo DSM " << stereo << " m, exported " << after << " m\n";
  EXPECT_LT(stereo, 1.5);
  EXPECT_LT(after, stereo + 0.1);
  const auto records = nlohmann::json::parse(ReadTextFile(o.out / "stages.json"));
  ASSERT_EQ(records["stages"][0]["name"], "stereo");
  const std::string first_run = records["stages"][0]["completed_utc"];
  const auto dsm_time = fs::last_write_time(o.out / "stereo" / "dsm.tif");
  // A rerun finds every stage complete.
  ASSERT_TRUE(RunTileJob(o).complete);
  EXPECT_EQ(fs::last_write_time(o.out / "stereo" / "dsm.tif"), dsm_time);
  // Another stereo configuration is another job: refused in the same folder unless restarted.
  o.config.stereo.max_pairs = 1;
  EXPECT_NE(Message([&] { RunTileJob(o); }).find("another configuration"), std::string::npos);
  o.restart = true;
  ASSERT_TRUE(RunTileJob(o).complete);
  const auto again = nlohmann::json::parse(ReadTextFile(o.out / "stereo" / "report.json"));
  EXPECT_EQ(again["pairs"].size(), 1u);
}

TEST(TileJobBadInput, AnotherConfigurationInTheSameFolder) {
  TileJobOptions o = Options("satsplat_job_cfg", 5);
  o.stop_after_iterations = 0;
  RunTileJob(o);
  o.config.optimise.iterations = 6;
  EXPECT_NE(Message([&] { RunTileJob(o); }).find("another configuration"), std::string::npos);
}

}  // namespace
}  // namespace satsplat::jobs
