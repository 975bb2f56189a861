#include "jobs/tile_job.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <nlohmann/json.hpp>

#include "compute/backend_choice.h"
#include "io/model_store.h"
#include "io/raster.h"
#include "jobs/runner.h"
#include "jobs/stages/registry.h"
#include "report/report.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/folder_lock.h"
#include "util/memory.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
using nlohmann::json;

bool TileOutputsValid(const fs::path& out, const JobConfig& config, std::string* why) {
  auto no = [&](std::string reason) {
    if (why) *why = std::move(reason);
    return false;
  };
  try {
    if (!fs::exists(out / "metrics.json")) return no("no metrics.json (the job did not finish)");
    if (!fs::exists(out / "job.toml") || !SameJobConfiguration(out / "job.toml", config)) {
      return no("job.toml differs from this run's configuration");
    }
    const json m = json::parse(ReadTextFile(out / "metrics.json"));
    if (m.value("format", "") != "satsplat-metrics") return no("metrics.json is not a satsplat metrics file");
    io::RasterFile(out / "dsm.tif").CheckReadable();
    const io::StoredModel model = io::ReadModelHdf5(out / "model.h5");
    if (model.surfels.size() != m.value("surfels", -1)) return no("model.h5 disagrees with metrics.json");
  } catch (const std::exception& e) {
    return no(e.what());
  }
  return true;
}

namespace {

// The images the job was told to use (a plan's choice per tile) must all be in the dataset, before any stage runs:
// a plan made from another dataset, or one whose images went missing, is refused rather than run on what is left.
void CheckTheNamedImagesExist(const TileJobOptions& options) {
  if (options.images.empty()) return;
  const io::Dataset dataset = io::ReadDataset(options.dataset);
  std::string missing;
  int count = 0;
  for (const auto& name : options.images) {
    const bool found = std::any_of(dataset.images.begin(), dataset.images.end(),
                                   [&](const io::SatImage& im) { return im.name == name; });
    if (!found) missing += (count++ == 0 ? "'" : ", '") + name + "'";
  }
  if (count > 0) {
    FailFile(options.dataset.string(), "has no image{} {}, which the job was told to use (the plan's)",
             count == 1 ? "" : "s", missing);
  }
}

}  // namespace

TileJobResult RunTileJob(const TileJobOptions& options) {
  options.config.Check();
  SetAllocationBudgetBytes(std::size_t(options.config.job.max_alloc_mib) << 20);
  CheckTheNamedImagesExist(options);
  JobContext ctx;
  ctx.options = options;
  fs::create_directories(options.out);
  const FolderLock lock(options.out);  // one job per folder
  const compute::SelectedBackend backend =
      compute::SelectBackend(compute::ParseBackendChoice(options.config.compute.backend), options.gpu_device);
  spdlog::info("compute: {}", backend.description);
  ctx.backend = backend.raster;
  std::vector<std::unique_ptr<Stage>> stages;
  for (const auto& name : options.config.job.Pipeline()) stages.push_back(MakeStage(name));
  const std::string toml = options.config.ToToml();
  const fs::path job_toml = options.out / "job.toml";
  if (options.restart && fs::exists(job_toml)) {
    spdlog::warn("{}: discarding the earlier job (--restart)", options.out.string());
    DiscardJob(options.out, stages);
  } else if (fs::exists(job_toml) && !SameJobConfiguration(job_toml, options.config)) {
    // A job that completed no stage with a model (a failed start, or one that stopped after stereo) is not a
    // result to protect: the new configuration takes the folder, and the stage hashes tell what to redo.
    const std::string claimed = StageThatClaimsFolder(options.out);
    if (!claimed.empty()) {
      FailFile(job_toml.string(),
               "this folder holds a job with another configuration (its {} stage completed); use a new --out, or "
               "--restart to discard that job",
               claimed);
    }
    // The records stay: a stage whose options did not change (the stereo stage's DSM) is not redone.
    spdlog::warn("{}: replacing the configuration of a job that completed no model stage", job_toml.string());
  }
  WriteTextAtomically(job_toml, toml);
  TileJobResult result;
  const StageStatus status = RunStages(ctx, stages);
  result.complete = status == StageStatus::kDone;
  result.interrupted = status == StageStatus::kInterrupted;
  if (!result.complete) return result;
  result.dsm = ctx.Out("dsm.tif");
  result.model_h5 = ctx.Out("model.h5");
  result.model_ply = ctx.Out("model.ply");
  result.metrics_json = ctx.Out("metrics.json");
  // The page a person reads (report/report.h), last; a job whose outputs are complete does not fail over it.
  if (fs::exists(result.metrics_json)) {
    try {
      result.report = report::WriteTileReport(options.out);
    } catch (const std::exception& e) {
      spdlog::warn("{}: the report was not written: {}", options.out.string(), e.what());
    }
  }
  return result;
}

}  // namespace satsplat::jobs
