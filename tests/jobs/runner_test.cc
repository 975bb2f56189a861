#include "jobs/runner.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "io/hdf5_file.h"
#include "io/model_store.h"
#include "jobs/stages/registry.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/interrupt.h"

namespace satsplat::jobs {
namespace {
namespace fs = std::filesystem;

// A stage that writes one JSON file and counts its runs; it can stop instead of finishing once.
class CountingStage : public Stage {
 public:
  CountingStage(std::string name, std::vector<std::string> keys, int* runs)
      : name_(std::move(name)), keys_(std::move(keys)), runs_(runs) {}
  std::string name() const override { return name_; }
  StageIo io(const JobContext&) const override {
    StageIo io;
    io.outputs = {name_ + ".json"};
    return io;
  }
  std::vector<std::string> option_keys() const override { return keys_; }
  StageStatus Run(JobContext& ctx) override {
    ++*runs_;
    if (stop_once_) {
      stop_once_ = false;
      return StageStatus::kStopped;
    }
    if (signal_after_) std::raise(SIGTERM);  // as Slurm at the time limit, while the stage runs
    WriteTextAtomically(ctx.Out(name_ + ".json"), "{\"runs\": " + std::to_string(*runs_) + "}\n");
    return StageStatus::kDone;
  }
  void StopOnce() { stop_once_ = true; }
  void SignalAfter(bool on) { signal_after_ = on; }

 private:
  std::string name_;
  std::vector<std::string> keys_;
  int* runs_;
  bool stop_once_ = false;
  bool signal_after_ = false;
};

struct Pipeline {
  int runs_a = 0, runs_b = 0, runs_c = 0;
  std::vector<std::unique_ptr<Stage>> stages;
  CountingStage* b = nullptr;
  Pipeline() {
    stages.push_back(std::make_unique<CountingStage>("a", std::vector<std::string>{"initialise."}, &runs_a));
    auto mid = std::make_unique<CountingStage>("b", std::vector<std::string>{"optimise."}, &runs_b);
    b = mid.get();
    stages.push_back(std::move(mid));
    stages.push_back(std::make_unique<CountingStage>("c", std::vector<std::string>{"export."}, &runs_c));
  }
};

JobContext Context(const std::string& name) {
  JobContext ctx;
  ctx.options.out = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(ctx.options.out);
  fs::create_directories(ctx.options.out);
  return ctx;
}

TEST(Runner, SkipsCompleteStagesAndRecordsEachOne) {
  JobContext ctx = Context("satsplat_runner_skip");
  Pipeline p;
  EXPECT_EQ(RunStages(ctx, p.stages), StageStatus::kDone);
  EXPECT_EQ(RunStages(ctx, p.stages), StageStatus::kDone);
  EXPECT_EQ(p.runs_a, 1);
  EXPECT_EQ(p.runs_b, 1);
  EXPECT_EQ(p.runs_c, 1);
  const auto records = nlohmann::json::parse(ReadTextFile(ctx.Out("stages.json")));
  EXPECT_EQ(records["format"], "satsplat-stages");
  ASSERT_EQ(records["stages"].size(), 3u);
  EXPECT_EQ(records["stages"][1]["name"], "b");
  EXPECT_EQ(records["stages"][1]["config_hash"],
            StageConfigHash(ctx.config(), {"optimise."}, StageConfigHash(ctx.config(), {"initialise."}, "")));
  EXPECT_GE(records["stages"][1]["seconds"].get<double>(), 0.0);
}

// The tile's extent, zone, heights and images start the hash chain: a job over another area (a plan whose tiles
// moved) reruns its stages; the same area skips them.
TEST(Runner, AnotherTileExtentHeightsOrImagesRerunTheStages) {
  JobContext ctx = Context("satsplat_runner_identity");
  Pipeline p;
  RunStages(ctx, p.stages);
  ctx.options.tile_utm = geo::UtmBox{436500, 3357700, 436564, 3357764};
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_a, 2);
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_a, 2);
  ctx.options.tile_utm->e1 += 0.5;
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_a, 3);
  ctx.options.heights = std::make_pair(-20.0, 40.0);
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_a, 4);
  ctx.options.images = {"A", "B"};
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_a, 5);
  ctx.options.tile_epsg = 32617;
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_a, 6);
  EXPECT_EQ(p.runs_c, 6);
  EXPECT_NE(TileIdentity(ctx.options), "");
  EXPECT_EQ(TileIdentity(TileJobOptions{}), "");  // a whole-dataset job: the chain starts as before
}

TEST(Runner, AnOutputThatDoesNotReadBackRerunsItsStageAndTheLaterOnes) {
  JobContext ctx = Context("satsplat_runner_corrupt");
  Pipeline p;
  RunStages(ctx, p.stages);
  WriteTextAtomically(ctx.Out("b.json"), "{\"runs\": ");  // truncated
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_a, 1);
  EXPECT_EQ(p.runs_b, 2);
  EXPECT_EQ(p.runs_c, 2);  // its input was redone
  fs::remove(ctx.Out("c.json"));
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_b, 2);
  EXPECT_EQ(p.runs_c, 3);
}

// A stage that writes a small model (model.h5) and counts its runs.
class ModelStage : public Stage {
 public:
  explicit ModelStage(int* runs) : runs_(runs) {}
  std::string name() const override { return "model"; }
  StageIo io(const JobContext&) const override {
    StageIo io;
    io.outputs = {"model.h5"};
    io.model = "model.h5";
    return io;
  }
  std::vector<std::string> option_keys() const override { return {"optimise."}; }
  StageStatus Run(JobContext& ctx) override {
    ++*runs_;
    io::StoredModel m;
    m.utm_epsg = 32617;
    m.surfels.Resize(2, 3);
    m.surfels.SetZero();  // Resize leaves the values unset: garbage could be non-finite
    m.surfels.quats.col(0).setOnes();
    io::WriteModelHdf5(ctx.Out("model.h5"), m);
    return StageStatus::kDone;
  }

 private:
  int* runs_;
};

// A model whose surfel centres read but whose other datasets do not (here the quaternions have a row fewer than
// the centres): not complete, so the stage and the later ones run again.
TEST(Runner, AModelWhoseCentresReadButNotTheRestRerunsItsStage) {
  JobContext ctx = Context("satsplat_runner_model");
  int runs_model = 0, runs_c = 0;
  std::vector<std::unique_ptr<Stage>> stages;
  stages.push_back(std::make_unique<ModelStage>(&runs_model));
  stages.push_back(std::make_unique<CountingStage>("c", std::vector<std::string>{"export."}, &runs_c));
  RunStages(ctx, stages);
  const fs::path model = ctx.Out("model.h5");
  {
    io::Hdf5File f = io::Hdf5File::Create(model);
    f.WriteAttribute("/", "format", io::kModelFormatName);
    f.WriteAttribute("/", "format_version", std::int64_t{io::kModelFormatVersion});
    f.WriteAttribute("/", "utm_epsg", std::int64_t{32617});
    f.WriteDataset<double>(io::kOriginDataset, {3}, {0, 0, 0});
    f.WriteDataset<float>(io::kMeansDataset, {2, 3}, std::vector<float>(6, 0.f));
    f.WriteDataset<float>(io::kFeaturesDataset, {2, 3}, std::vector<float>(6, 0.f));
    f.WriteDataset<float>(io::kQuatsDataset, {1, 4}, {1, 0, 0, 0});
    f.Close();
  }
  ASSERT_NO_THROW(io::ReadModelPositionsHdf5(model));  // what a check of the centres alone would pass
  std::string why;
  EXPECT_FALSE(OutputReadsBack(model, &why));
  EXPECT_NE(why.find("inconsistent lengths: dataset 'surfels/quats'"), std::string::npos) << why;
  RunStages(ctx, stages);
  EXPECT_EQ(runs_model, 2);
  EXPECT_EQ(runs_c, 2);
  EXPECT_NO_THROW(io::ReadModelHdf5(model));
}

TEST(Runner, AMissingRecordRerunsTheStage) {
  // Outputs written but no record (a run killed between the two): the stage runs again.
  JobContext ctx = Context("satsplat_runner_record");
  Pipeline p;
  RunStages(ctx, p.stages);
  WriteTextAtomically(ctx.Out("stages.json"), "not json");
  RunStages(ctx, p.stages);
  EXPECT_EQ(p.runs_a, 2);
  EXPECT_EQ(p.runs_c, 2);
}

TEST(Runner, AStoppedStageStopsTheJobAndResumes) {
  JobContext ctx = Context("satsplat_runner_stop");
  Pipeline p;
  p.b->StopOnce();
  EXPECT_EQ(RunStages(ctx, p.stages), StageStatus::kStopped);
  EXPECT_EQ(p.runs_c, 0);
  EXPECT_FALSE(fs::exists(ctx.Out("c.json")));
  EXPECT_EQ(RunStages(ctx, p.stages), StageStatus::kDone);
  EXPECT_EQ(p.runs_a, 1);
  EXPECT_EQ(p.runs_b, 2);
  EXPECT_EQ(p.runs_c, 1);
}

// SIGTERM while a stage runs: that stage finishes (its own loop would checkpoint), no later stage starts, and the
// job reports itself interrupted; the rerun skips the finished stages and runs the rest.
TEST(Runner, AnInterruptBetweenStagesStopsTheJobBeforeTheNextOne) {
  JobContext ctx = Context("satsplat_runner_interrupt");
  Pipeline p;
  ClearInterrupt();  // installs the handlers
  p.b->SignalAfter(true);
  EXPECT_EQ(RunStages(ctx, p.stages), StageStatus::kInterrupted);
  EXPECT_TRUE(InterruptRequested());
  EXPECT_EQ(p.runs_b, 1);
  EXPECT_EQ(p.runs_c, 0);
  p.b->SignalAfter(false);
  ClearInterrupt();
  EXPECT_EQ(RunStages(ctx, p.stages), StageStatus::kDone);
  EXPECT_EQ(p.runs_a, 1);
  EXPECT_EQ(p.runs_b, 1);
  EXPECT_EQ(p.runs_c, 1);
}

TEST(Runner, ConfigHashFollowsTheStagesKeysAndChains) {
  JobConfig c;
  const std::string h = StageConfigHash(c, {"optimise."}, "");
  EXPECT_EQ(h.size(), 16u);
  JobConfig other = c;
  other.Set("export.ply=false");
  EXPECT_EQ(StageConfigHash(other, {"optimise."}, ""), h);  // not its key
  other.Set("optimise.iterations=10");
  EXPECT_NE(StageConfigHash(other, {"optimise."}, ""), h);
  EXPECT_NE(StageConfigHash(c, {"job.seed"}, ""), StageConfigHash(c, {"job.seed", "job.log_every"}, ""));
  EXPECT_NE(StageConfigHash(c, {"optimise."}, "0000000000000001"), h);  // chained to the previous stage
}

TEST(Runner, OutputReadsBackByKind) {
  JobContext ctx = Context("satsplat_runner_kinds");
  std::string why;
  EXPECT_FALSE(OutputReadsBack(ctx.Out("none.json"), &why));
  EXPECT_EQ(why, "missing");
  WriteTextAtomically(ctx.Out("empty.png"), "");
  EXPECT_FALSE(OutputReadsBack(ctx.Out("empty.png"), &why));
  EXPECT_EQ(why, "empty");
  WriteTextAtomically(ctx.Out("bad.tif"), "not a tiff");
  EXPECT_FALSE(OutputReadsBack(ctx.Out("bad.tif"), &why));
  WriteTextAtomically(ctx.Out("bad.h5"), "not hdf5");
  EXPECT_FALSE(OutputReadsBack(ctx.Out("bad.h5"), &why));
  EXPECT_NE(why.find("bad.h5"), std::string::npos) << why;
  WriteTextAtomically(ctx.Out("ok.json"), "{}");
  EXPECT_TRUE(OutputReadsBack(ctx.Out("ok.json"), &why));
}

TEST(StageRegistry, BuiltinsByNameAndExtensions) {
  EXPECT_EQ(MakeStage("optimise")->name(), "optimise");
  EXPECT_EQ(DefaultPipeline(),
            (std::vector<std::string>{"stereo", "views", "initialise", "optimise", "refine", "export"}));
  try {
    MakeStage("stereo-someday");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("unknown stage 'stereo-someday' (known: stereo, views, initialise"),
              std::string::npos)
        << e.what();
  }
  int runs = 0;
  RegisterStage({"registry-probe", "a test stage", [&runs] {
                   return std::make_unique<CountingStage>("registry-probe", std::vector<std::string>{}, &runs);
                 }});
  EXPECT_TRUE(IsRegisteredStage("registry-probe"));
  EXPECT_THROW(RegisterStage({"registry-probe", "again", nullptr}), Error);
  EXPECT_THROW(RegisterStage({"two words", "bad", nullptr}), Error);
}

TEST(StageRegistry, TheConfigurationChecksThePipeline) {
  JobConfig c;
  EXPECT_EQ(c.job.Pipeline(), DefaultPipeline());
  c.Set("job.stages=\"stereo, views, initialise ,optimise, refine,export\"");
  EXPECT_EQ(c.job.Pipeline(), DefaultPipeline());
  auto message = [&c](const std::string& set) {
    try {
      c.Set(set);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  std::string m = message("job.stages=\"views,initialise,refine-someday,export\"");
  EXPECT_NE(m.find("configuration key 'job.stages' names an unknown stage 'refine-someday'"), std::string::npos)
      << m;
  m = message("job.stages=\"views,initialise,optimise,optimise,export\"");
  EXPECT_NE(m.find("'optimise' twice"), std::string::npos) << m;
  m = message("job.stages=\"initialise,optimise,export\"");
  EXPECT_NE(m.find("must start with the views stage (after the stereo stage when it runs), got initialise,"
                   "optimise,export"),
            std::string::npos)
      << m;
  m = message("job.stages=\"views,stereo,initialise,optimise,export\"");
  EXPECT_NE(m.find("may name the stereo stage only first"), std::string::npos) << m;
  m = message("job.stages=\"views,initialise,optimise\"");
  EXPECT_NE(m.find("must end with the export stage"), std::string::npos) << m;
  EXPECT_EQ(c.job.Pipeline(), DefaultPipeline());  // a refused value leaves the configuration as it was
}

}  // namespace
}  // namespace satsplat::jobs
