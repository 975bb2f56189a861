#pragma once
// One stage of the tile job (after PDAL's stage lifecycle): a name, the files it reads and writes relative to the
// job folder, the configuration keys it depends on, a Ready step that runs on every run of the job (in-memory
// state for the stages after it), and a Run step that writes its outputs atomically and returns done or stopped.
// The runner (jobs/runner.h) skips Run when the outputs read back valid and the stage's recorded configuration
// hash matches; docs/architecture.md, "The tile job: a pipeline of stages", draws the pipeline.

#include <string>
#include <vector>

#include "jobs/job_context.h"

namespace satsplat::jobs {

enum class StageStatus {
  kDone,     // outputs written
  kStopped,  // stopped on request before its end (a checkpoint holds its state); the job stops here
  // stopped by SIGTERM or SIGINT (util/interrupt.h) at a step boundary, its state saved (a checkpoint at the
  // iteration reached, the refine stage's finished views); the job stops here and a rerun continues it
  kInterrupted,
};

struct StageIo {
  // Files of the job folder the stage reads, beyond the latest model.
  std::vector<std::string> inputs;
  // Reads the latest model of the stages before it (JobContext::LatestModel).
  bool reads_model = false;
  // Files the stage writes. The stage is complete when every one reads back valid (OutputReadsBack).
  std::vector<std::string> outputs;
  // The output that the stages after this one read as the latest model ("" when the stage writes none), and
  // the DSM rendered from it, when the stage writes one.
  std::string model;
  std::string dsm;
  // The DSM of the model the stage read, when it writes one (the export's before/after scores of the stage).
  std::string dsm_before;
  // A JSON output whose keys the export merges into metrics.json, in pipeline order ("" for none).
  std::string summary;
};

class Stage {
 public:
  virtual ~Stage() = default;
  virtual std::string name() const = 0;
  // What it reads and writes; may depend on the configuration and on the views (export's renders).
  virtual StageIo io(const JobContext& ctx) const = 0;
  // The configuration keys it depends on: full keys ("job.seed") or prefixes ending in '.' ("optimise.").
  virtual std::vector<std::string> option_keys() const = 0;
  // Runs on every run of the job, before the completeness check: state the later stages need in memory.
  virtual void Ready(JobContext& /*ctx*/) {}
  // Files or folders that hold the stage's resumable state (a checkpoint): never outputs, removed when the
  // folder's job is discarded (a new configuration, --restart).
  virtual std::vector<std::string> state_files() const { return {}; }
  virtual StageStatus Run(JobContext& ctx) = 0;
};

// True when `path` reads back as the kind of file its extension says: .json parses, .tif opens and its first and
// last rows read, .h5 is a satsplat model that reads whole (io::ReadModelHdf5), anything else exists and is not
// empty.
// Otherwise false with the reason in *why.
bool OutputReadsBack(const std::filesystem::path& path, std::string* why);

}  // namespace satsplat::jobs
