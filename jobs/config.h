#pragma once
// The tile job's configuration: every weight, schedule and switch with the paper's default, read from a TOML
// file and overridden by `--set key=value`. Keys are dotted paths (`optimise.iterations`,
// `optimise.weights.shadow`); unknown keys and out-of-range values are errors that name the key (and the file).

#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "optim/trainer.h"
#include "photogrammetry/bias_adjustment.h"
#include "photogrammetry/dsm_to_surfels.h"
#include "photogrammetry/fusion.h"
#include "photogrammetry/pairs.h"
#include "refine/refine.h"
#include "util/memory.h"

namespace satsplat::jobs {

struct InitialiseConfig {
  // Where the initial DSM comes from: "stereo" (the stereo stage, from the images), "dsm" (the file `dsm`), or
  // "auto" (the default: stereo when `dsm` is empty, the file otherwise).
  std::string method = "auto";
  std::string dsm;                     // initial DSM GeoTIFF (method dsm)
  double samples_per_flat_cell = 1.0;  // DSM -> surfels: expected surfels per flat DSM cell
  int max_samples_per_cell = 8;        // cap on steep (facade) cells
  // Surfel scale (Gaussian std) over the local sample spacing. 0.5 keeps a nadir render of the initial surfels
  // as sharp as the DSM (at 1.0, the 3DGS nearest-neighbour choice, building edges blur; docs/benchmarks.md).
  double scale_per_spacing = 0.5;
  // Fill the DSM's holes from their rims before sampling (photogrammetry::FillDsmHoles): without surfels a hole
  // renders black and casts no shadow. satsplat's choice; the paper does not say how SatSplat treats holes.
  bool fill_holes = true;
  // Flat candidate surfels at the local ground level under the DSM's steep, raised cells, a second hypothesis the
  // images can choose where stereo interpolated an occluded strip (photogrammetry::GroundCandidates). satsplat's
  // addition; the paper starts from the DSM surface only.
  bool ground_candidates = true;
  double ground_window_m = photogrammetry::kDefaultGroundWindowM;
  double ground_candidate_opacity = photogrammetry::kDefaultCandidateOpacity;
  double ground_candidate_min_slope_deg = photogrammetry::kDefaultCandidateMinSlopeDeg;
  double ground_upper_opacity = photogrammetry::kDefaultUpperOpacity;  // the DSM surfels over the candidates
  void Check() const;  // OptionError naming the field (util/options.h)
  // The method in effect: true when the stereo stage makes the initial DSM.
  bool UsesStereo() const { return method == "stereo" || (method == "auto" && dsm.empty()); }
};

// The stereo stage (photogrammetry/stereo.h): the initial DSM from the images alone.
struct StereoConfig {
  int max_pairs = photogrammetry::kDefaultMaxPairs;
  double gsd_m = photogrammetry::kFusionGsdM;
  // The stereo DSM covers the tile grown by this much on each side, so that the matcher's edge effects and the
  // fusion's hole filling stay outside the tile and neighbouring tiles agree in their overlap (satsplat's choice).
  double margin_m = kDefaultStereoMarginM;
  // Ellipsoidal height range of the scene; both 0: the plan's, else the images' metadata (min_alt / max_alt),
  // else the RPC height offset +- io::kDefaultHeightHalfRangeM.
  double heights_lo_m = 0, heights_hi_m = 0;
  double min_intersection_deg = geo::kStereoMinIntersectionDeg;  // paper: 5-30 deg pairs
  double max_intersection_deg = geo::kStereoMaxIntersectionDeg;
  bool adjust_biases = true;  // RPC bias adjustment before matching (photogrammetry/bias_adjustment.h)
  // Scale of the adjustment's second robust solve (Cauchy), pixels; 0: the Huber solve alone.
  double bias_cauchy_px = photogrammetry::kBiasRefineCauchyScalePx;
  void Check() const;
  static constexpr double kDefaultStereoMarginM = 8.0;
};

// Monocular depth maps from a model worker's `depth` op (docs/formats.md, "The worker protocol"), for the images
// that have no depth/<image>.tif of their own: the views stage asks the worker for the depth of each view's window
// (jobs/tile_depth.h). Off by default (no worker): the depth prior then uses the dataset's maps only.
struct DepthConfig {
  std::string worker;     // the worker's command line (worker::SplitCommand); "": none
  std::string model_dir;  // the worker's model folder ("" for none); must exist
  double request_timeout_s = worker::kDefaultRequestTimeoutSeconds;
  void Check() const;
};

struct ExportConfig {
  double dsm_gsd_m = 0.5;  // DFC2019 truth grid
  bool ply = true;
  bool renders = true;  // PNG renders of the training views
  // Fill the model DSMs' holes (cells with alpha <= 0.5) from their measured neighbours and flag them in the
  // mask layer (jobs/model_dsm.h, kDsmFillMethod; docs/formats.md). satsplat's choice: the DFC2019 scoring of
  // the paper assumes a complete DSM, and MAE over the measured cells alone rewards a sparser DSM.
  bool fill_holes = true;
  void Check() const;
};

// Where the renders run (src/compute/backend_choice.h). Not part of the stages' configuration hashes nor of
// what makes a folder's job "another configuration": a job checkpointed on the CPU resumes on a GPU.
struct ComputeConfig {
  // auto (a CUDA device when the build has one, one is visible and it passes the parity probe; else the CPU),
  // cpu, or cuda (the device, or an error at the start of the job).
  std::string backend = "auto";
  // Device memory a tile may plan for, GiB; 0: what the device has free when the stage starts. A tile whose plan
  // (optim::DeviceMemoryPlan) exceeds it fails at the start of its optimise or refine stage.
  double gpu_memory_gb = 0;
  void Check() const;
  static constexpr double kMaxGpuMemoryGb = 4096;
};

struct JobSettings {
  // The tile job's stages in order, by registered name (jobs/stages/registry.h), comma-separated.
  std::string stages = "stereo,views,initialise,optimise,refine,export";
  std::uint64_t seed = 1;
  int checkpoint_every =
      500;             // iterations between optimise checkpoints (a multiple of optimise.densification.every)
  int log_every = 50;  // iterations between progress log lines off a terminal
  // The most one allocation whose size an input decides may take, MiB (util/memory.h: raster windows, DSM grids);
  // a larger one is refused naming the file and the size.
  int max_alloc_mib = int(kDefaultAllocationBudgetBytes >> 20);
  // `stages` split at the commas.
  std::vector<std::string> Pipeline() const;
  void Check() const;
};

struct JobConfig {
  InitialiseConfig initialise;
  StereoConfig stereo;
  optim::OptimiseOptions optimise;
  refine::RefineOptions refine;  // the refine stage (paper: shadow-guided generative refinement)
  DepthConfig depth;             // monocular depth from a worker (the depth prior's maps)
  ExportConfig exports;
  ComputeConfig compute;
  JobSettings job;

  // Applies a TOML file; FileError naming the file and the key on any problem. A relative initialise.dsm in the
  // file is taken relative to the file's folder and stored absolute.
  void LoadToml(const std::filesystem::path& path);
  // Applies one `key=value` (value in TOML syntax: 1500, 0.2, true, "path"); Error naming the key. A relative
  // initialise.dsm is taken relative to the working directory and stored absolute.
  void Set(const std::string& assignment);
  // Every struct's Check() (util/options.h) and the checks that join keys; OptionError naming the full key and
  // printing the value.
  void Check() const;
  // The effective configuration as TOML (written beside the outputs and into the model's attributes).
  std::string ToToml() const;
  // ToToml without the keys that change where a job runs, not what it computes (compute.*): two jobs with the
  // same ResultToml are the same job.
  std::string ResultToml() const;
  // Every key with its current value as TOML text, in the table's order (stage hashes, ToToml).
  std::vector<std::pair<std::string, std::string>> Values() const;
  // Every key with its current value and its documentation, for `--help-config`.
  static std::vector<std::pair<std::string, std::string>> Keys();

 private:
  std::string TomlOf(bool with_placement) const;
};

// The configuration of `reconstruct` and `run`: the defaults, then the TOML file (when `toml` is not empty), then
// each `key=value` of `sets` in order, then Check().
JobConfig LoadJobConfig(const std::filesystem::path& toml, const std::vector<std::string>& sets);

// True when the job.toml at `path` (ToToml's) describes the same job as `config`: their ResultToml agree
// (compute.* may differ: where it runs). False when the file does not read as a configuration.
bool SameJobConfiguration(const std::filesystem::path& path, const JobConfig& config);

// `path` made absolute against the working directory, lexically normalised (--init-dsm and --set use it).
std::string AbsolutePath(const std::string& path);

}  // namespace satsplat::jobs
