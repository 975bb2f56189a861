#pragma once
// The tile job: stages initialise -> optimise -> export on one tile, sharing one small stage interface (after
// PDAL's stages): a name, whether its outputs are complete, and a run step that writes them atomically. A job
// rerun in the same folder skips complete stages and resumes the optimisation from its last checkpoint.
//
// OUT/job.toml                  effective configuration (a rerun with another configuration is refused)
// OUT/initialise/model.h5       surfels from the initial DSM, albedo from the images
// OUT/optimise/checkpoint.h5    model, optimiser state, iteration and RNG, every job.checkpoint_every
// OUT/optimise/model.h5         the optimised model
// OUT/dsm.tif                   nadir median-altitude render on the DSM grid, UTM, nodata -9999
// OUT/model.h5, OUT/model.ply   the model (docs/formats.md)
// OUT/renders/<image>.png       the training views as the model renders them
// OUT/metrics.json              written last: the job is complete when it exists

#include <array>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "geo/frame.h"
#include "io/dataset.h"
#include "jobs/checkpoint.h"
#include "jobs/config.h"
#include "optim/trainer.h"

namespace satsplat::jobs {

struct TileJobOptions {
  std::filesystem::path dataset;
  std::filesystem::path out;
  JobConfig config;
  // Called every iteration with the step's statistics and the planned total (progress display).
  std::function<void(const optim::StepStats&, int total)> on_step;
  // Stop after this many iterations of the optimise stage in this run (tests of resume); -1: no limit.
  int stop_after_iterations = -1;
  // The tile's extent in UTM metres (west, south, east, north), in the init DSM's zone; the init DSM is cropped
  // to it. Unset: the init DSM's extent (one tile, `satsplat reconstruct`).
  std::optional<std::array<double, 4>> tile_utm;
  // When not empty, only these images (by name) are used; others are left out (the plan's choice per tile).
  std::vector<std::string> images;
};

struct TileJobResult {
  std::filesystem::path dsm, model_h5, model_ply, metrics_json;
  bool complete = false;  // false when stopped early (stop_after_iterations)
};

// Everything the stages share.
struct JobContext {
  TileJobOptions options;
  io::Dataset dataset;
  std::optional<geo::TileFrame> frame;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // tile box in the tile frame (the init DSM's extent)
  double z_min = 0, z_max = 0;            // altitude range in the tile frame
  double source_gsd_m = 0.5;
  std::vector<optim::TrainingView> views;
  std::filesystem::path Out(const std::string& rel) const { return options.out / rel; }
};

class Stage {
 public:
  virtual ~Stage() = default;
  virtual std::string name() const = 0;
  virtual bool Complete(const JobContext& ctx) const = 0;
  virtual void Run(JobContext& ctx) = 0;
};

// Runs the job. Throws satsplat::Error / FileError on bad input (fewer than 2 images, an init DSM in another
// CRS or not covering the images, a bad configuration).
TileJobResult RunTileJob(const TileJobOptions& options);

// True when `out` holds a complete tile job of configuration `config_toml` whose outputs read back: metrics.json
// parses, dsm.tif and model.h5 open. Otherwise false, with the reason in *why (when not null). Used by
// `satsplat run --resume`.
bool TileOutputsValid(const std::filesystem::path& out, const std::string& config_toml, std::string* why);

}  // namespace satsplat::jobs
