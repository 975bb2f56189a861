// The optimise stage (paper, "Geometric optimization"): the trainer from the latest model, checkpointed every
// job.checkpoint_every iterations so that a stopped or killed run resumes bit for bit; writes the optimised
// model and a summary (PSNR of the training views before and after, the last losses).

#include <spdlog/spdlog.h>

#include <nlohmann/json.hpp>
#include <optional>

#include "io/model_store.h"
#include "jobs/checkpoint.h"
#include "jobs/stages/registry.h"
#include "jobs/step_profile.h"
#include "optim/trainer.h"
#include "splat/backend.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/interrupt.h"
#include "util/timer.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The last checkpoint, and the one before it, kept until the last has been written and read back: a checkpoint
// that is corrupt (a disk fault, a file truncated by a full disk) falls back to the one before.
constexpr const char* kCheckpoint = "optimise/checkpoint.h5";
constexpr const char* kPreviousCheckpoint = "optimise/checkpoint.prev.h5";

// Writes the trainer's state as the new last checkpoint, keeping the previous one, and reads it back. The last
// one on disk is one that read back (ReadNewestCheckpoint removes those that do not), so the rotation never puts
// a corrupt checkpoint in place of a good previous one.
void SaveCheckpoint(const JobContext& ctx, const optim::Trainer& trainer) {
  const fs::path last = ctx.Out(kCheckpoint), previous = ctx.Out(kPreviousCheckpoint);
  if (fs::exists(last)) fs::rename(last, previous);
  WriteCheckpoint(last, trainer.SaveState());
  (void)ReadCheckpoint(last);  // a checkpoint that does not read back is an error now, not at the resume
}

// The state of the newest checkpoint that reads back; none when there is none (the stage then starts from its
// beginning, with a warning naming the checkpoints that did not read back). Those are removed: the next save
// would otherwise rotate a corrupt last checkpoint over the good previous one this resume came from.
std::optional<optim::TrainerState> ReadNewestCheckpoint(const JobContext& ctx) {
  std::optional<optim::TrainerState> state;
  std::string unreadable;
  for (const char* rel : {kCheckpoint, kPreviousCheckpoint}) {
    const fs::path p = ctx.Out(rel);
    if (!fs::exists(p)) continue;
    try {
      state = ReadCheckpoint(p);
      break;
    } catch (const Error& e) {
      spdlog::warn("optimise: {} does not read back ({}); removed, trying the checkpoint before it", p.string(),
                   e.what());
      fs::remove(p);
      unreadable += (unreadable.empty() ? "" : ", ") + p.string();
    }
  }
  if (!state && !unreadable.empty()) {
    spdlog::warn("optimise: no checkpoint reads back ({}); the stage starts from its beginning", unreadable);
  }
  return state;
}

double MeanPsnr(const optim::Trainer& t) {
  double s = 0;
  for (int i = 0; i < int(t.views().size()); ++i) {
    const auto& v = t.views()[std::size_t(i)];
    s += optim::Psnr(t.RenderView(i), v.target, v.mask.empty() ? nullptr : &v.mask);
  }
  return s / double(t.views().size());
}

class OptimiseStage : public Stage {
 public:
  std::string name() const override { return "optimise"; }
  StageIo io(const JobContext&) const override {
    StageIo io;
    io.reads_model = true;
    io.outputs = {"optimise/model.h5", "optimise/summary.json"};
    io.model = "optimise/model.h5";
    io.summary = "optimise/summary.json";
    return io;
  }
  std::vector<std::string> option_keys() const override {
    return {"optimise.", "job.seed", "job.checkpoint_every"};
  }
  std::vector<std::string> state_files() const override { return {kCheckpoint, kPreviousCheckpoint}; }
  StageStatus Run(JobContext& ctx) override {
    const JobConfig& cfg = ctx.options.config;
    optim::SceneModel init = FromStored(io::ReadModelHdf5(ctx.LatestModel().model));
    optim::OptimiseOptions oo = ctx.WithCompute(cfg.optimise);
    oo.seed = cfg.job.seed;
    optim::Trainer trainer(ctx.views, init, oo, ctx.HalfExtent(), ctx.source_gsd_m);
    ctx.MakeResident(&trainer, oo, "optimise");
    if (oo.backend != nullptr && oo.backend->on_device())
      spdlog::info("optimise: device memory plan {}", trainer.PlanDeviceMemory().Describe());
    if (oo.distortion_ndc)
      spdlog::info("optimise: distortion on NDC depth, one unit {:.2f} m", trainer.depth_unit_m());
    fs::create_directories(ctx.Out("optimise"));
    if (auto state = ReadNewestCheckpoint(ctx)) {
      trainer.LoadState(*state);
      spdlog::info("optimise: resuming at iteration {} from its checkpoint", trainer.iteration());
    } else {
      const double psnr = MeanPsnr(trainer);
      WriteTextAtomically(ctx.Out("optimise/start.json"), json{{"psnr_before_db", psnr}}.dump(2) + "\n");
    }
    Timer timer;
    int run = 0;
    optim::StepStats last;
    StepProfile profile;
    while (trainer.iteration() < oo.iterations) {
      if (ctx.options.stop_after_iterations >= 0 && run >= ctx.options.stop_after_iterations) {
        SaveCheckpoint(ctx, trainer);
        return StageStatus::kStopped;
      }
      if (InterruptRequested()) {  // SIGTERM / SIGINT: no iteration since the last checkpoint is lost
        SaveCheckpoint(ctx, trainer);
        spdlog::warn("optimise: {} at iteration {}: checkpoint written", InterruptSignalName(),
                     trainer.iteration());
        return StageStatus::kInterrupted;
      }
      last = trainer.Step();
      profile.Add(last.seconds);
      ++run;
      if (ctx.options.on_step) ctx.options.on_step(last, oo.iterations);
      if (trainer.iteration() % cfg.job.checkpoint_every == 0 && trainer.iteration() < oo.iterations) {
        SaveCheckpoint(ctx, trainer);
      }
    }
    if (profile.steps() > 0) spdlog::info("optimise: {}", profile.Line());
    const double psnr_after = MeanPsnr(trainer);
    io::StoredModel stored = ctx.ToStored(trainer.model());
    stored.attributes["iteration"] = std::to_string(trainer.iteration());
    io::WriteModelHdf5(ctx.Out("optimise/model.h5"), stored);
    json start = json::parse(ReadTextFile(ctx.Out("optimise/start.json")));
    start["psnr_after_db"] = psnr_after;
    start["iterations"] = trainer.iteration();
    start["seconds_last_run"] = timer.Seconds();
    start["surfels"] = trainer.model().surfels.size();
    start["step_profile_last_run"] = profile.ToJson();
    start["last_losses"] = {{"total", last.loss_total}, {"img", last.loss_img},      {"shadow", last.loss_shadow},
                            {"norm", last.loss_norm},   {"dist", last.loss_dist},    {"ent", last.loss_ent},
                            {"depth", last.loss_depth}, {"refine", last.loss_refine}};
    WriteTextAtomically(ctx.Out("optimise/summary.json"), start.dump(2) + "\n");
    return StageStatus::kDone;
  }
};

}  // namespace

std::unique_ptr<Stage> MakeOptimiseStage() { return std::make_unique<OptimiseStage>(); }

}  // namespace satsplat::jobs
