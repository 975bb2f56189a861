#pragma once
// What the stages of a tile job share: the job's options, the dataset, the tile frame and box, the training
// views, and the models the stages have written so far (docs/architecture.md, "The tile job: a pipeline of
// stages").

#include <array>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "geo/frame.h"
#include "geo/utm_box.h"
#include "io/dataset.h"
#include "io/model_store.h"
#include "jobs/config.h"
#include "optim/model.h"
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
  // Discard the folder's earlier job (stage records, checkpoints) and run every stage anew (`--restart`).
  bool restart = false;
  // The tile's extent in UTM metres, in the init DSM's zone (or tile_epsg's); the init DSM is cropped to it.
  // Unset: the init DSM's extent (one tile, `satsplat reconstruct`), which stereo takes from the images'
  // common coverage.
  std::optional<geo::UtmBox> tile_utm;
  // The UTM zone (EPSG 326zz / 327zz) of tile_utm for the stereo stage; 0: the zone of the images' centre.
  int tile_epsg = 0;
  // The scene's ellipsoidal height range (the plan's) for the stereo stage, unless stereo.heights_* are set.
  std::optional<std::pair<double, double>> heights;
  // When not empty, only these images (by name) are used; others are left out (the plan's choice per tile).
  std::vector<std::string> images;
  // The rank's GPU (cluster::BindGpu, an index into our CUDA_VISIBLE_DEVICES), given to the model workers as their
  // CUDA_VISIBLE_DEVICES (worker::CudaVisibleDevices) so that each rank's worker uses the rank's GPU; -1: the
  // workers inherit our environment.
  int gpu_device = -1;
};

// A model written by a stage, with the DSM the stage rendered from it (empty when it wrote none). Paths are
// absolute.
struct ModelRecord {
  std::string stage;
  std::filesystem::path model;
  std::filesystem::path dsm;
  std::filesystem::path dsm_before;  // the DSM of the model the stage read (StageIo::dsm_before), or empty
};

struct JobContext {
  TileJobOptions options;
  io::Dataset dataset;
  std::optional<geo::TileFrame> frame;
  double x0 = 0, y0 = 0, x1 = 0, y1 = 0;  // tile box in the tile frame (the init DSM's extent)
  double z_min = 0, z_max = 0;            // altitude range in the tile frame
  double source_gsd_m = 0.5;
  std::vector<optim::TrainingView> views;
  // The dataset's held-out images (test.txt) over the tile: never trained on; the export stage renders and
  // scores them (docs/eval.md, "Held-out views").
  std::vector<optim::TrainingView> heldout;
  // The initial DSM the views and initialise stages read: initialise.dsm, or the stereo stage's DSM; and the RPC
  // corrections the views apply (empty: none), both set by the stereo stage's Ready.
  std::filesystem::path init_dsm, rpc_corrections;
  // The models of the stages run or skipped so far, in pipeline order (the runner appends each stage's model);
  // and the stages' summaries (JSON files whose keys the export merges into metrics.json).
  std::vector<ModelRecord> models;
  std::vector<std::filesystem::path> summaries;
  // compute.backend resolved at the job's start (compute::SelectBackend; never null while stages run).
  const splat::RasterBackend* backend = nullptr;

  std::filesystem::path Out(const std::string& rel) const { return options.out / rel; }
  const JobConfig& config() const { return options.config; }
  // The model that a stage reads: the last one written before it. Error when no earlier stage wrote one.
  const ModelRecord& LatestModel() const;
  // The first model of the pipeline (the initialisation's), for the before/after scores.
  const ModelRecord& FirstModel() const;
  // Half the longer side of the tile box (novel-camera targets, the trainer's scene extent).
  double HalfExtent() const { return 0.5 * std::max(x1 - x0, y1 - y0); }
  // The optimisation options `base` with the job's backend and device memory budget (compute.*).
  optim::OptimiseOptions WithCompute(optim::OptimiseOptions base) const {
    base.backend = backend;
    base.gpu_memory_gb = options.config.compute.gpu_memory_gb;
    return base;
  }
  // On a device backend, the trainer's step made resident on the device (compute/resident.h), logged under
  // `stage`; nothing on the CPU.
  void MakeResident(optim::Trainer* trainer, const optim::OptimiseOptions& optimise, const char* stage) const;
  // The model in the store's schema: frame, per-image names, the job's configuration as an attribute.
  io::StoredModel ToStored(const optim::SceneModel& model) const;
};

optim::SceneModel FromStored(const io::StoredModel& stored);

}  // namespace satsplat::jobs
