#pragma once
// The tile job: the stages of `job.stages` (default views -> initialise -> optimise -> export) on one tile, run
// by jobs/runner.h (docs/architecture.md, "The tile job: a pipeline of stages"). A job rerun in the same folder
// skips complete stages and resumes the optimisation from its last checkpoint.
//
// OUT/job.toml                  effective configuration (a rerun with another configuration is refused)
// OUT/views.json                the training views: cameras over the tile, windows, sun directions
// OUT/initialise/model.h5       surfels from the initial DSM, albedo from the images
// OUT/initialise/dsm.tif        the initial model's DSM (and dsm_mask.tif: measured / filled cells)
// OUT/optimise/checkpoint.h5    model, optimiser state, iteration and RNG, every job.checkpoint_every
// OUT/optimise/model.h5         the optimised model
// OUT/optimise/summary.json     PSNR before and after, iterations, the last losses
// OUT/dsm.tif                   nadir median-altitude render of the latest model on the DSM grid, UTM, -9999,
//                               holes filled (export.fill_holes)
// OUT/dsm_mask.tif              its mask layer: 0 measured, 1 filled, 255 no value (docs/formats.md)
// OUT/model.h5, OUT/model.ply   the latest model (docs/formats.md)
// OUT/renders/<image>.png       the training views as the model renders them
// OUT/views/<image>.png         the training images as the job read them (the renders' references)
// OUT/masks/<image>.png         their pixels that see the tile (255), the ones the losses and the report score
// OUT/heldout/{renders,views,masks}/<image>.png   the held-out (test.txt) images' renders, images, tile masks
// OUT/stages.json               per completed stage: configuration hash, seconds, time (written after it)
// OUT/metrics.json              written last of the stages' outputs: the job is complete when it exists
// OUT/report/index.html         the report (report/report.h), written after metrics.json

#include <filesystem>
#include <string>

#include "jobs/job_context.h"

namespace satsplat::jobs {

struct TileJobResult {
  std::filesystem::path dsm, model_h5, model_ply, metrics_json;
  std::filesystem::path report;  // OUT/report/index.html; empty when it could not be written (a warning says why)
  bool complete = false;         // false when stopped early (stop_after_iterations) or interrupted
  // Stopped by SIGTERM or SIGINT (util/interrupt.h) with its state saved: a rerun continues it.
  bool interrupted = false;
};

// Runs the job. An interrupt (SIGTERM, SIGINT; the caller installs the handlers, util/interrupt.h) stops it at the
// next step boundary with a checkpoint: the result is incomplete and interrupted. Throws satsplat::Error /
// FileError on bad input (fewer than 2 images, an init DSM in another CRS or not covering the images, a bad
// configuration).
TileJobResult RunTileJob(const TileJobOptions& options);

// True when `out` holds a complete tile job of configuration `config` (SameJobConfiguration) whose outputs read
// back: metrics.json parses, dsm.tif and model.h5 open. Otherwise false, with the reason in *why (when not null).
// Used by `satsplat run --resume`.
bool TileOutputsValid(const std::filesystem::path& out, const JobConfig& config, std::string* why);

}  // namespace satsplat::jobs
