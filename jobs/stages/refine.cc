// The refine stage (paper, "Shadow-guided generative refinement"; docs/architecture.md, "The refine stage"):
// refine.cycles cycles, each of refine.pseudo_views pseudo views (src/refine/sampler.h) rendered shadow-cast from
// the current model, refined by the worker (refine.worker, the worker protocol of docs/formats.md), then
// refine.iterations iterations of the trainer on the refined views mixed with the original images
// (src/refine/refine.h). The worker starts first, so that one that cannot start is an error before any work.
//
// Files (docs/formats.md, "The refine folder"): per cycle k, refine/cycle_<k>/input_<i>.tif (the shadow-cast
// render, the worker's input), view_<i>.tif (the refined view) and manifest.json (the views refined so far, with
// their cameras and suns, and the hash of the configuration they were made under), the trainer's checkpoint
// during the cycle and model.h5 at its end. A resumed stage skips the cycles with a model, reuses every refined
// view its manifest lists (no worker request), and resumes the cycle's training from its checkpoint. Outputs:
// refine/model.h5, refine/dsm.tif (its DSM), refine/dsm_before.tif (the DSM of the model it started from, for the
// export's before/after scores) and refine/summary.json.

#include "refine/refine.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <optional>

#include "io/model_store.h"
#include "jobs/checkpoint.h"
#include "jobs/model_dsm.h"
#include "jobs/runner.h"
#include "jobs/stages/registry.h"
#include "jobs/step_profile.h"
#include "optim/trainer.h"
#include "refine/sampler.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/interrupt.h"
#include "util/timer.h"
#include "worker/client.h"
#include "worker/files.h"
#include "worker/process.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kModel = "refine/model.h5";
constexpr const char* kDsm = "refine/dsm.tif";
constexpr const char* kDsmBefore = "refine/dsm_before.tif";
constexpr const char* kSummary = "refine/summary.json";
constexpr const char* kWorkerLog = "refine/worker.log";
constexpr const char* kManifestFormat = "satsplat-refine-cycle";
constexpr int kManifestVersion = 1;
// The in-tree backend of the default worker (refine.worker = ""): repairs renders without a neural prior.
constexpr const char* kDefaultBackend = "classical";
// The centre of the sun's time window when no image has an acquisition time: 2019-01-01, the centre of the
// paper's 2014-2024 window (Implementation).
constexpr int kFallbackWindowCentreYear = 2019;
// Generator streams of a cycle's trainer (the view seeds use 0 .. N - 1 and the sampler's -1).
constexpr int kTrainerStream = -2;

std::string CycleDir(int k) { return fmt::format("refine/cycle_{}", k); }
std::string CycleFile(int k, const std::string& name) { return CycleDir(k) + "/" + name; }
std::string InputName(int i) { return fmt::format("input_{:04d}.tif", i); }
std::string ViewName(int i) { return fmt::format("view_{:04d}.tif", i); }

// What the cycles' files depend on: every key of the stages up to this one, the dataset and the images.
std::string CycleHash(const JobContext& ctx) {
  std::string images;
  for (const auto& v : ctx.views) images += v.name + ",";
  return StageConfigHash(ctx.config(),
                         {"initialise.", "optimise.", "refine.", "job.seed", "job.stages", "job.checkpoint_every",
                          "export.dsm_gsd_m"},
                         ctx.options.dataset.string() + "|" + images);
}

// The median acquisition time of the job's images, or the fallback.
UtcTime WindowCentre(const JobContext& ctx) {
  std::vector<double> t;
  for (const auto& v : ctx.views) {
    for (const auto& im : ctx.dataset.images) {
      if (im.name == v.name && im.acquisition_time) t.push_back(im.acquisition_time->PosixSeconds());
    }
  }
  if (t.empty()) {
    UtcTime c;
    c.year = kFallbackWindowCentreYear;
    spdlog::warn("refine: no image has an acquisition time; the sun window is centred on {}", c.Iso8601());
    return c;
  }
  std::sort(t.begin(), t.end());
  return UtcTime::FromPosixSeconds(t[t.size() / 2]);
}

refine::SceneSite Site(const JobContext& ctx, const optim::SceneModel& model) {
  refine::SceneSite s;
  s.centre = {0.5 * (ctx.x0 + ctx.x1), 0.5 * (ctx.y0 + ctx.y1)};
  s.half_extent_m = ctx.HalfExtent();
  s.target_altitude_m = model.surfels.size() > 0 ? model.surfels.means_in_tile.col(2).cast<double>().mean() : 0.0;
  s.source_gsd_m = ctx.source_gsd_m;
  const Eigen::Vector3d llh = ctx.frame->LonLatHFromTile({s.centre.x(), s.centre.y(), 0});
  s.lon_deg = llh.x();
  s.lat_deg = llh.y();
  s.meridian_convergence_deg = ctx.frame->MeridianConvergenceDeg(llh.x(), llh.y());
  s.window_centre = WindowCentre(ctx);
  return s;
}

double MeanPsnr(const optim::Trainer& t) {
  double s = 0;
  for (int i = 0; i < int(t.views().size()); ++i) {
    const auto& v = t.views()[std::size_t(i)];
    s += optim::Psnr(t.RenderView(i), v.target, v.mask.empty() ? nullptr : &v.mask);
  }
  return s / double(t.views().size());
}

// The cycle's manifest when it reads back under this configuration; a fresh one otherwise (with the cycle's
// stale files removed).
json LoadManifest(const JobContext& ctx, int k, const std::string& hash) {
  const fs::path path = ctx.Out(CycleFile(k, "manifest.json"));
  if (fs::exists(path)) {
    try {
      json m = json::parse(ReadTextFile(path));
      if (m.value("format", "") == kManifestFormat && m.value("version", 0) == kManifestVersion &&
          m.value("config_hash", "") == hash && m.contains("views") && m["views"].is_array()) {
        return m;
      }
      spdlog::warn("refine: {} was made under another configuration; cycle {} starts anew", path.string(), k);
    } catch (const std::exception& e) {
      spdlog::warn("refine: {} is unreadable ({}); cycle {} starts anew", path.string(), e.what(), k);
    }
  }
  fs::remove_all(ctx.Out(CycleDir(k)));
  fs::create_directories(ctx.Out(CycleDir(k)));
  return {{"format", kManifestFormat}, {"version", kManifestVersion}, {"config_hash", hash}, {"cycle", k},
          {"complete", false},         {"views", json::array()}};
}

void SaveManifest(const JobContext& ctx, int k, const json& m) {
  WriteTextAtomically(ctx.Out(CycleFile(k, "manifest.json")), m.dump(2) + "\n");
}

// Whether cycle k is complete under this configuration: its manifest says so and its model reads back.
bool CycleComplete(const JobContext& ctx, int k, const std::string& hash) {
  const fs::path path = ctx.Out(CycleFile(k, "manifest.json"));
  if (!fs::exists(path)) return false;
  try {
    const json m = json::parse(ReadTextFile(path));
    if (m.value("format", "") != kManifestFormat || m.value("config_hash", "") != hash ||
        !m.value("complete", false))
      return false;
  } catch (const std::exception&) {
    return false;
  }
  return OutputReadsBack(ctx.Out(CycleFile(k, "model.h5")), nullptr);
}

// The pseudo view's geometry: its sampler draws, camera (tile frame) and sun. Kept in the cycle's manifest and
// sent to the worker as the request's "view" (with the frame: docs/formats.md, "The worker protocol").
json ViewGeometry(const refine::PseudoViewSpec& v) {
  const auto& c = v.camera;
  return {{"target_ndc", {v.target_ndc.x(), v.target_ndc.y()}},
          {"azimuth_deg", v.azimuth_deg},
          {"elevation_deg", v.elevation_deg},
          {"zoom", v.zoom},
          {"camera",
           {{"W", {c.W(0, 0), c.W(0, 1), c.W(0, 2), c.W(1, 0), c.W(1, 1), c.W(1, 2)}},
            {"b", {c.b.x(), c.b.y()}},
            {"width", c.width},
            {"height", c.height}}},
          {"sun",
           {{"utc", v.sun_time.Iso8601()},
            {"azimuth_deg", v.sun.azimuth_deg},
            {"elevation_deg", v.sun.elevation_deg},
            {"draws", v.sun_draws},
            {"dir_in_tile", {v.sun_dir_in_tile.x(), v.sun_dir_in_tile.y(), v.sun_dir_in_tile.z()}}}}};
}

json ViewEntry(const refine::PseudoViewSpec& v, std::uint64_t seed, const worker::CallInfo& info) {
  json e = {{"index", v.index}, {"input", InputName(v.index)}, {"view", ViewName(v.index)}, {"worker_seed", seed}};
  e.update(ViewGeometry(v));
  e["worker_seconds"] = info.worker_seconds;
  e["attempts"] = info.attempts;
  return e;
}

const json* FindView(const json& manifest, int i) {
  for (const auto& e : manifest["views"]) {
    if (e.value("index", -1) == i) return &e;
  }
  return nullptr;
}

// A view the manifest lists whose files read back: its input and refined image; nullopt otherwise.
std::optional<std::pair<io::Image, io::Image>> ReadRefinedView(const JobContext& ctx, int k,
                                                               const refine::PseudoViewSpec& v) {
  try {
    const fs::path in = ctx.Out(CycleFile(k, InputName(v.index))), out = ctx.Out(CycleFile(k, ViewName(v.index)));
    worker::ValidateImage(out, worker::kRgbBands, v.camera.width, v.camera.height, true);
    io::Image input = worker::ReadInputImage(in);
    if (input.bands != worker::kRgbAlphaBands || input.width != v.camera.width || input.height != v.camera.height)
      return std::nullopt;
    return std::make_pair(std::move(input), worker::ReadInputImage(out));
  } catch (const Error& e) {
    spdlog::warn("refine: cycle {} view {} does not read back ({}); refining it again", k, v.index, e.what());
    return std::nullopt;
  }
}

class RefineStage : public Stage {
 public:
  std::string name() const override { return "refine"; }
  StageIo io(const JobContext& ctx) const override {
    StageIo io;
    io.reads_model = true;
    if (!ctx.config().refine.enabled) return io;  // passes the latest model on
    io.outputs = {kModel, kDsm, kDsmBefore, kSummary};
    io.model = kModel;
    io.dsm = kDsm;
    io.dsm_before = kDsmBefore;
    io.summary = kSummary;
    return io;
  }
  std::vector<std::string> option_keys() const override {
    return {"refine.", "optimise.", "job.seed", "job.checkpoint_every", "export.dsm_gsd_m"};
  }
  // The cycle folders (pseudo views, manifests, checkpoints, cycle models): discarded with the job
  // (--restart), so that a restarted job asks the worker again.
  std::vector<std::string> state_files() const override {
    std::vector<std::string> dirs;
    for (int k = 0; k < refine::kMaxCycles; ++k) dirs.push_back(CycleDir(k));
    return dirs;
  }
  StageStatus Run(JobContext& ctx) override {
    const JobConfig& cfg = ctx.options.config;
    const refine::RefineOptions& r = cfg.refine;
    if (!r.enabled) {
      spdlog::info("refine: switched off (refine.enabled = false); the latest model passes on");
      return StageStatus::kDone;
    }
    // The worker first: one that cannot start is an error before any work.
    worker::WorkerOptions wo;
    wo.command = r.worker.empty() ? worker::InTreeWorkerCommand(kDefaultBackend) : worker::SplitCommand(r.worker);
    wo.model_dir = r.model_dir;
    wo.request_timeout_s = r.request_timeout_s;
    wo.required_ops = {worker::Op::kRefine};
    wo.environment = worker::CudaVisibleDevices(ctx.options.gpu_device, std::getenv("CUDA_VISIBLE_DEVICES"));
    fs::create_directories(ctx.Out("refine"));
    wo.log_path = ctx.Out(kWorkerLog).string();
    worker::WorkerClient client(wo);
    try {
      client.Start();
    } catch (const Error& e) {
      Fail("refine: the worker (refine.worker = \"{}\") cannot start: {}", r.worker, e.what());
    }
    spdlog::info("refine: worker '{}' (backend '{}') ready", fmt::join(wo.command, " "),
                 client.handshake().backend);

    optim::SceneModel model = FromStored(io::ReadModelHdf5(ctx.LatestModel().model));
    optim::OptimiseOptions base = ctx.WithCompute(cfg.optimise);
    base.seed = cfg.job.seed;
    const optim::OptimiseOptions oo = refine::CycleOptions(base, r);
    WriteModelDsm(ctx, model, ctx.Out(kDsmBefore));
    const double psnr_before = MeanPsnr(optim::Trainer(ctx.views, model, oo, ctx.HalfExtent(), ctx.source_gsd_m));
    const std::string hash = CycleHash(ctx);

    int first = 0;
    for (int k = r.cycles - 1; k >= 0; --k) {
      if (CycleComplete(ctx, k, hash)) {
        model = FromStored(io::ReadModelHdf5(ctx.Out(CycleFile(k, "model.h5"))));
        first = k + 1;
        spdlog::info("refine: cycles 0 to {} complete, resuming after them", k);
        break;
      }
    }
    int requests = 0, reused = 0;
    double worker_seconds = 0;
    json cycles = json::array();
    for (int k = first; k < r.cycles; ++k) {
      Timer cycle_timer;
      const refine::SceneSite site = Site(ctx, model);
      const splat::Radiometry reference = refine::ReferenceRadiometry(model, ctx.views, r.colour_reference);
      const auto specs = refine::SamplePseudoViews(r.sampler, site, cfg.job.seed, k, r.pseudo_views);
      json manifest = LoadManifest(ctx, k, hash);
      std::vector<optim::FixedRadiometryView> extra;
      int cycle_requests = 0;
      double cycle_worker_seconds = 0;
      Timer views_timer;
      for (const auto& v : specs) {
        std::optional<std::pair<io::Image, io::Image>> files;
        if (FindView(manifest, v.index)) files = ReadRefinedView(ctx, k, v);
        if (files) {
          ++reused;
        } else {
          if (InterruptRequested()) {  // the manifest holds the views refined so far; a rerun reuses them
            spdlog::warn("refine: {} in cycle {} before view {}: the views refined so far are kept",
                         InterruptSignalName(), k, v.index);
            return StageStatus::kInterrupted;  // the client's destructor ends the worker
          }
          io::Image input = refine::RenderPseudoInput(model.surfels, reference, v, oo);
          const fs::path in = ctx.Out(CycleFile(k, InputName(v.index)));
          const fs::path out = ctx.Out(CycleFile(k, ViewName(v.index)));
          worker::WriteImage(in, input);
          worker::RefineParams params;
          params.prompt = refine::kPaperPrompt;
          params.seed = refine::WorkerSeed(cfg.job.seed, k, v.index);
          params.width = v.camera.width;
          params.height = v.camera.height;
          json view = ViewGeometry(v);
          view["frame"] = {
              {"utm_epsg", ctx.frame->zone().Epsg()},
              {"origin_utm_h", {ctx.frame->origin().x(), ctx.frame->origin().y(), ctx.frame->origin().z()}}};
          params.view = view.dump();
          worker::CallInfo info;
          try {
            info = client.Refine(in, out, params);
          } catch (const Error&) {
            // The signal reached the worker too (Ctrl-C to the process group, Slurm's SIGTERM to the job's
            // processes): an interrupt, not a failure; the manifest keeps the views done.
            if (InterruptRequested()) return StageStatus::kInterrupted;
            throw;
          }
          ++cycle_requests;
          cycle_worker_seconds += info.worker_seconds;
          auto& list = manifest["views"];
          list.erase(std::remove_if(list.begin(), list.end(),
                                    [&](const json& e) { return e.value("index", -1) == v.index; }),
                     list.end());
          list.push_back(ViewEntry(v, params.seed, info));
          SaveManifest(ctx, k, manifest);
          files = std::make_pair(std::move(input), worker::ReadInputImage(out));
        }
        extra.push_back(refine::PseudoTrainingView(v, files->first, files->second, reference));
      }
      const double views_seconds = views_timer.Seconds();
      requests += cycle_requests;
      worker_seconds += cycle_worker_seconds;

      optim::OptimiseOptions co = oo;
      co.seed = refine::ViewSeed(cfg.job.seed, k, kTrainerStream);
      optim::Trainer trainer(ctx.views, model, co, ctx.HalfExtent(), ctx.source_gsd_m);
      trainer.SetExtraViews(std::move(extra), r.mix_ratio);
      ctx.MakeResident(&trainer, co, "refine");
      const fs::path checkpoint = ctx.Out(CycleFile(k, "checkpoint.h5"));
      if (fs::exists(checkpoint)) {
        try {
          trainer.LoadState(ReadCheckpoint(checkpoint));
          spdlog::info("refine: cycle {} resumes at iteration {} from its checkpoint", k, trainer.iteration());
        } catch (const Error& e) {
          spdlog::warn("refine: {} does not read back ({}); cycle {} trains from its start", checkpoint.string(),
                       e.what(), k);
        }
      }
      Timer train_timer;
      optim::StepStats last;
      StepProfile profile;
      while (trainer.iteration() < co.iterations) {
        if (InterruptRequested()) {
          // A checkpoint at the iteration reached: no iteration is lost. Off a densification step the resumed
          // cycle restarts the densification statistics of the interval (docs/reliability.md).
          WriteCheckpoint(checkpoint, trainer.SaveState());
          spdlog::warn("refine: {} in cycle {} at iteration {}: checkpoint written", InterruptSignalName(), k,
                       trainer.iteration());
          return StageStatus::kInterrupted;  // the client's destructor ends the worker
        }
        last = trainer.Step();
        profile.Add(last.seconds);
        if (ctx.options.on_step) ctx.options.on_step(last, co.iterations);
        const int it = trainer.iteration();
        // Checkpoints on densification steps only, so that a resumed cycle is the uninterrupted one.
        if (it % cfg.job.checkpoint_every == 0 && it % co.densification.every == 0 && it < co.iterations) {
          WriteCheckpoint(checkpoint, trainer.SaveState());
        }
      }
      model = trainer.model();
      io::StoredModel stored = ctx.ToStored(model);
      stored.attributes["refine_cycle"] = std::to_string(k);
      io::WriteModelHdf5(ctx.Out(CycleFile(k, "model.h5")), stored);
      fs::remove(checkpoint);
      const double seconds = cycle_timer.Seconds();
      manifest["complete"] = true;
      manifest["seconds"] = seconds;
      SaveManifest(ctx, k, manifest);
      spdlog::info(
          "refine: cycle {} done in {:.1f} s ({} worker requests, {:.2f} s of worker time; {} iterations "
          "in {:.1f} s, {} surfels)",
          k, seconds, cycle_requests, cycle_worker_seconds, co.iterations, train_timer.Seconds(),
          model.surfels.size());
      if (profile.steps() > 0) spdlog::info("refine: cycle {} {}", k, profile.Line());
      cycles.push_back(
          {{"cycle", k},
           {"seconds", seconds},
           {"views_seconds", views_seconds},
           {"training_seconds", train_timer.Seconds()},
           {"worker_requests", cycle_requests},
           {"worker_seconds", cycle_worker_seconds},
           {"worker_seconds_per_view", cycle_requests > 0 ? cycle_worker_seconds / cycle_requests : 0.0},
           {"last_loss_img", last.loss_img},
           {"step_profile", profile.ToJson()},
           {"surfels", model.surfels.size()}});
    }

    io::StoredModel stored = ctx.ToStored(model);
    stored.attributes["refine_cycles"] = std::to_string(r.cycles);
    io::WriteModelHdf5(ctx.Out(kModel), stored);
    WriteModelDsm(ctx, model, ctx.Out(kDsm));
    const double psnr_after = MeanPsnr(optim::Trainer(ctx.views, model, oo, ctx.HalfExtent(), ctx.source_gsd_m));
    const json summary = {{"refine",
                           {{"cycles", r.cycles},
                            {"iterations_per_cycle", r.iterations},
                            {"pseudo_views", r.pseudo_views},
                            {"worker", fmt::format("{}", fmt::join(wo.command, " "))},
                            {"worker_backend", client.handshake().backend},
                            {"cycles_reused", first},
                            {"worker_requests_this_run", requests},
                            {"views_reused_this_run", reused},
                            {"worker_seconds_this_run", worker_seconds},
                            {"worker_seconds_per_view", requests > 0 ? worker_seconds / requests : 0.0},
                            {"cycles_this_run", cycles},
                            {"psnr_before_db", psnr_before},
                            {"psnr_after_db", psnr_after},
                            {"surfels", model.surfels.size()}}}};
    WriteTextAtomically(ctx.Out(kSummary), summary.dump(2) + "\n");
    client.Shutdown();
    return StageStatus::kDone;
  }
};

}  // namespace

std::unique_ptr<Stage> MakeRefineStage() { return std::make_unique<RefineStage>(); }

}  // namespace satsplat::jobs
