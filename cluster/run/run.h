#pragma once
// `satsplat run`: the tiles of a plan on MPI ranks (docs/architecture.md, "Distribution: plan, run, mosaic
// (tiling, cluster, mosaic)"). Rank 0 coordinates a dynamic queue (a worker asks, the coordinator answers with a
// tile or stop) and works too, on a thread of its own, so that alone it runs everything; each rank runs the tile
// job in OUT/tiles/<id>/. A tile that throws is recorded as failed with its message and the run goes on; no tile
// error calls MPI_Abort. After the queue is empty rank 0 writes the mosaic.
//
// OUT/plan.json       the plan (copied at the first run; a resumed run must bring the same plan)
// OUT/job.toml        the effective job configuration, shared by every tile
// OUT/.satsplat.lock  rank 0's lock on the folder (util/folder_lock.h): one run per folder
// OUT/status.json     rewritten atomically after every event (tile started, done, failed or interrupted)
// OUT/tiles/<id>/     the tile jobs (jobs/tile_job.h)
// OUT/mosaic/         dsm.tif (COG), gaussians.h5, gaussians.ply, mosaic.json

#include <mpi.h>

#include <filesystem>
#include <string>

#include "jobs/config.h"

namespace satsplat::cluster {

// Format of OUT/status.json (`format` "satsplat-run-status").
inline constexpr int kStatusFormatVersion = 1;

struct RunOptions {
  std::filesystem::path plan;
  std::filesystem::path out;
  jobs::JobConfig config;
  bool resume = false;
  double blend_band_m = 0.0;  // mosaic::kDefaultBlendBandM
  int gpu_device = -1;        // this rank's bound GPU (BindGpu), for the tile jobs' workers; -1: none
};

struct RunSummary {
  // interrupted: tiles stopped by SIGTERM / SIGINT with their checkpoints (util/interrupt.h); after a signal no
  // tile starts, and `pending` counts those left for `run --resume`. Both are broadcast to every rank.
  int tiles = 0, done = 0, failed = 0, skipped = 0, reused = 0, interrupted = 0, pending = 0;
};

// Runs the plan on the ranks of `comm` (every rank calls it; MPI is initialised by the caller, and the interrupt
// handlers installed by it). Returns the
// summary on every rank (rank 0's counts are authoritative). Throws Error on every rank, with rank 0's message,
// when the run cannot start (a bad plan, OUT holding another run, ...).
RunSummary RunPlan(const RunOptions& options, MPI_Comm comm);

// The mosaic of a run folder: the DSMs and Gaussians of its complete tiles. Returns the number of tiles used.
int MosaicRun(const std::filesystem::path& out, double blend_band_m);

}  // namespace satsplat::cluster
