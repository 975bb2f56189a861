#pragma once
// The geometric optimisation stage (paper section "Geometric optimization"): per iteration one training view
// with the shadowed image formation, L_img + shadow entropy + normal consistency + distortion + opacity entropy
// (+ Pearson depth during the first iterations), one Adam step; then one extra step of L_refine on a random
// novel camera (multi-scale geometric refinement, optim/multiscale.h); densification every 100 iterations
// (a DensifyStrategy, optim/densify.h).

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "optim/adam.h"
#include "optim/densify_math.h"
#include "optim/losses.h"
#include "optim/model.h"
#include "splat/image_formation.h"
#include "splat/rasterizer.h"
#include "util/rng.h"

namespace satsplat::optim {

struct TrainingView {
  std::string name;
  splat::AffineCamera camera;                                  // fitted to the image's RPC over the tile
  Eigen::Vector3d sun_dir_in_tile = Eigen::Vector3d::UnitZ();  // towards the sun, tile (grid) frame
  splat::Image<float> target;                                  // 3 x H x W, values in [0, 1]
  splat::Image<float> mono_depth;  // optional relative depth (larger = further), 1 x H x W
  // Pixels that see the tile (1) or beyond it (0), 1 x H x W; empty = all. Losses are means over these only,
  // so the world outside the tile's surfels does not pull on them.
  splat::Image<float> mask;
};

// A training view whose radiometry is held fixed: the refine stage's pseudo views (paper, "Novel View Sampling":
// rendered with the colours already in a colour space, C a + c folded into the albedo), each with its own camera,
// sun (view.sun_dir_in_tile) and target. Its C, c and L_a are `radiometry`, never optimised, and it has no
// camera offset.
struct FixedRadiometryView {
  TrainingView view;
  splat::Radiometry radiometry;
};

// Learning rates per parameter group (paper, Implementation section).
struct LearningRates {
  double color_correction = 1e-4;  // C and c
  double colors = 2.5e-3;          // surfel albedo features
  double ambient = 1e-2;           // L_a
  // Means, metres per step at the start, decaying exponentially to means_final_ratio of it by the last
  // iteration (3DGS's position schedule). The paper's 2.5e-2 is in its normalised scene units (SatSplat casts
  // the scene into NDC from its bounds); in metres it moves surfels by metres within a hundred steps. satsplat
  // starts at 1e-2 m: with the distortion in NDC and the rotations held (below) it improves roofs and open
  // ground where 2.5e-3 m barely moves them in 1,500 iterations (docs/benchmarks.md, issue 5).
  double means = 1e-2;
  double means_final_ratio = 0.01;
  double opacities = 7.5e-2;
  // Rotations (quaternion components per step). The paper's 1e-3 is satsplat's default no longer: from a
  // stereo DSM's rounded building edges, rotation updates turn the steep edge surfels flatter, and the nadir DSM
  // then reads them as a ring of mid-height surface around every building (tiny, 1,500 iterations: MAE_reg
  // beside buildings 1.56 -> 2.80 m at 1e-3, 1.91 m at 1e-4, 1.65 m held; docs/benchmarks.md, issue 5). The
  // orientations stay those of the DSM's tangents; `--set optimise.lr.rotations=0.001` restores the paper's.
  double rotations = 0.0;
  double scales = 1e-3;
  double camera_offsets = 1e-2;  // pixels; satsplat's choice (the paper does not optimise them)
  void Check() const;            // OptionError naming the field (util/options.h)
};

struct DensifyOptions {
  int every = 100;  // paper: every 100 iterations
  int start = 500;  // 3DGS starts at 500 iterations
  int stop = 6000;  // half of the paper's 12,000 iterations (3DGS stops at half its schedule too)
  // Mean screen-space gradient of the mean-position (3DGS/gsplat: 2e-4 on |dL/d mean2D| in NDC units, i.e.
  // pixels x W / 2, for a loss that is a mean over the image's pixels). That statistic scales with the
  // surfel's size relative to the image: at one GSD, a 180 px tile crop reports 4-5x the gradient of the
  // paper's ~800 px DFC2019 crops for the same surfel and the same error, and 2e-4 selected nearly every
  // visible surfel (docs/benchmarks.md). satsplat therefore thresholds the NDC gradient the surfel would have
  // in an image of reference_image_px (ReferenceNdcGrad): the threshold keeps its paper meaning whatever the
  // crop.
  double grad_threshold = 2e-4;
  double reference_image_px = 800;   // JAX crops of DFC2019 as the paper trains on (JAX_068_001: 746 x 815)
  double split_scale_m = 1.0;        // surfels larger than this are split, smaller ones cloned (2 x the 0.5 m DSM)
  double split_scale_divisor = 1.6;  // 3DGS
  double prune_opacity = 5e-3;       // paper
  double max_growth = 4.0;           // never more than this many times the initial surfel count
  void Check() const;
};

// The novel cameras of the multi-scale refinement (paper, "Multi-scale geometric refinement" and the
// Implementation section; optim/multiscale.h, SampleNovelCamera). The paper works in the scene's NDC, where the
// scene spans [-1, 1] and a training view maps it onto the image's [-1, 1]: its targets t on
// {-0.25, 0, 0.25}^2 are fractions of the scene's half extent, and its zoom s multiplies that scene scale sigma,
// so a view at zoom s sees 1 / s of the scene's side (a nadir view: a square of side 2 h / s around t).
// satsplat's scene is the tile: sigma = image_size / (2 h) pixels per metre.
struct MultiscaleOptions {
  // Novel view size in pixels (square). The paper renders its novel views at the training images' size;
  // satsplat renders the same footprint on fewer pixels (the step is a CPU render with backward): 96 px over a
  // 2 h / s footprint.
  int image_size = 96;
  double zoom_min = 4.0, zoom_max = 6.0;                     // paper: s ~ U(4, 6), relative to sigma
  double elevation_min_deg = 5.0, elevation_max_deg = 86.0;  // paper
  double target_grid = 0.25;  // paper: targets on {-0.25, 0, 0.25}^2 in NDC, i.e. x the tile's half extent h
  // true: L_refine takes "an additional optimization step" (paper) with its own moments (RefineOptimiser);
  // false: its gradient joins the main step's and Adam takes one step on the sum, so the paper's weights
  // (lambda = 0.05) set its share of the update. docs/benchmarks.md ("Multi-scale refinement") compares them.
  bool own_step = true;
  // L_refine's opacity entropy on every surfel (true: the paper's L_ent = sum_i H(alpha_i) over all Gaussians,
  // which under Adam fades every faint surfel at the full opacity rate once per iteration) or only on those its
  // geometric terms reach (false). Measured on small (docs/benchmarks.md, 200 iterations): the global push is
  // what made the old refinement pay (0.749 -> 0.697 m, beside the ground candidates' upper layer); here
  // 0.712 m with it, 0.757 m without (roofs sink with it: open).
  bool entropy_all = true;
  void Check() const;
};

struct OptimiseOptions {
  int iterations = 12000;  // paper
  bool shadows = true;     // shadow casting from the start (paper)
  bool multiscale = true;
  bool depth_prior = true;            // used only where views carry mono_depth
  int depth_prior_iterations = 3000;  // paper
  bool densify = true;
  bool camera_offsets = false;
  // Iterations at the start that update only appearance (albedo, C, c, L_a), so that the geometry does not
  // absorb the initial errors of the ambient light and the gains through the shadows. satsplat's addition.
  int appearance_warmup = 0;
  double shadow_density = 0.4;                 // rho (paper)
  double shadow_bias_m = splat::kShadowBiasM;  // epsilon (splat/image_formation.h; 0: the paper's)
  // Shadow test and normal consistency on the altitude of the surface (blend / alpha) rather than the raw
  // blend, which shrinks towards z = 0 where alpha < 1 (splat/image_formation.h). false: the raw blends.
  bool normalise_altitude = true;
  // Shadow test on the main view's median altitude (splat/image_formation.h; true by default, satsplat's
  // departure from the paper's blend: docs/benchmarks.md, "what the shadows do").
  bool median_receiver = true;
  // Diagnostics (splat::ImageFormationOptions::receiver_gradient, caster_gradient).
  bool shadow_receiver_gradient = true;
  bool shadow_caster_gradient = true;
  double sun_margin_factor = 2.0;  // sun view size relative to the main view (EOGS)
  // Distortion in normalised depth (2DGS computes it on NDC depth; SatSplat casts the scene into NDC from its
  // bounds): the rasterizer's m^2 divided by the square of DepthUnitM(), the half-range of the initial surfels'
  // altitudes. In m^2 (false), lambda_dist = 0.05 pulls a roof edge and the ground it overlaps together with
  // ~H^2 / 4 per mixed pixel, which sank roofs and raised the ground beside them (docs/benchmarks.md, issue 5).
  bool distortion_ndc = true;
  LossWeights weights;
  LearningRates lr;
  DensifyOptions densification;
  MultiscaleOptions refine;
  std::uint64_t seed = 1;
  // Where the renders run and how much device memory a run may plan for: the job's compute.backend and
  // compute.gpu_memory_gb (src/compute/backend_choice.h resolves them), not keys of the optimise stage (they
  // change where the step runs, not what it computes). backend null: the CPU rasterizer; gpu_memory_gb 0: the
  // device's free memory. With a device backend the Trainer plans its memory (Trainer::DeviceMemoryPlan) and
  // refuses a tile that cannot fit.
  const splat::RasterBackend* backend = nullptr;
  double gpu_memory_gb = 0;
  // OptionError naming the field ("weights.ssim") and its value (util/options.h); src/optim/options.cc.
  void Check() const;
};

// Wall seconds of one step's phases (the step profile the optimise stage logs and writes to its summary).
struct StepTimes {
  double render = 0;    // forward renders of the training view (main, sun, visibility)
  double losses = 0;    // the image and shadow losses and their per-pixel gradients
  double backward = 0;  // the training view's one backward (image formation, geometric terms, rasterizer)
  double geometry = 0;  // normal consistency, distortion, the depth prior on the main render; opacity entropy
  double refine = 0;    // the multi-scale refinement's novel view (render, L_refine, backward, its own step)
  double update = 0;    // Adam on the surfels and the per-image groups
  double densify = 0;   // densification's statistics and its prune / clone / split
  double Total() const { return render + losses + backward + geometry + refine + update + densify; }
  StepTimes& operator+=(const StepTimes& o);
};

struct StepStats {
  int iteration = 0;
  int view = 0;
  double loss_total = 0, loss_img = 0, loss_shadow = 0, loss_norm = 0, loss_dist = 0, loss_ent = 0, loss_depth = 0,
         loss_refine = 0;
  double psnr = 0;  // of the training view rendered this step
  int surfels = 0;
  StepTimes seconds;
};

// Everything a checkpoint needs to resume bit for bit.
struct TrainerState {
  int iteration = 0;
  SceneModel model;
  std::vector<std::pair<std::string, AdamGroup>> groups;  // by name
  std::string rng_state;
  std::vector<int> order;  // the current epoch's view order
  int order_pos = 0;
  int initial_surfels = 0;
};

class DensifyStrategy;  // optim/densify.h
class ResidentStep;     // optim/resident_step.h
// The refinement step's own optimiser state: Adam moments of the surfels' geometry apart from the main step's.
// The paper says "an additional optimization step" and no more; a second step on the main step's moments
// re-applies most of the main loss's momentum (beta1 = 0.9), also to the surfels the novel view never sees, so
// that L_refine's own gradient is a tenth of its update. satsplat gives L_refine its own moments and updates
// the geometry only of the surfels its geometric terms reach (AdamGroup::UpdateRows; optim/multiscale.h,
// RefineStep); the opacities all take the step while the entropy covers all (MultiscaleOptions::entropy_all).
// Checkpointed as refine/means, refine/quats, refine/scales, refine/opacities; densification selects and
// appends them with the main groups.
struct RefineOptimiser {
  AdamGroup means, quats, scales, opacities;
};

// The options of the shadowed image formation (splat/image_formation.h) that the optimisation renders with.
splat::ImageFormationOptions ImageFormationOptionsOf(const OptimiseOptions& options);

// The device memory of the optimisation's largest step on a device backend (OptimiseOptions::backend): the
// main and sun renders' states together plus the larger of their backwards (splat::PlanRenderMemory), at the
// surfel count densification may reach (max_growth x the initial count) and kPlannedEntriesPerSurfel, over
// every view (training, pseudo, and the multi-scale refinement's novel view); plus the resident step's buffers
// (ResidentSurfelBytes, every view's target, mask and mono depth, kResidentFloatsPerPixel per pixel of the largest
// view and the refinement render's state), as a device backend runs the step resident (compute/resident.h).
// Floats (4-byte values) per main-view pixel the resident step and its device cores hold besides the renders'
// states and the views' images, plus the surfels' channels: the image formation's planes and their gradients
// (about 25: A, S's share, q, D_sun, V, R, the gradients of R, V, A, alpha), the geometry terms' output gradients
// and scratch (13), the losses' scratch (the SSIM filters' moments and their gradients, 20), the shading
// backward's copies of its inputs (16) and its deterministic scatter's entries (16), the rasterizer backward's
// copies of the output gradients (6 besides the channels), with room. Ours, counted from the buffers.
inline constexpr int kResidentFloatsPerPixel = 104;
struct DeviceMemoryPlan {
  std::size_t bytes = 0;
  int surfels = 0;                      // the count planned for
  int view_width = 0, view_height = 0;  // the main view of the step that needs the most
  int sun_width = 0, sun_height = 0;    // its sun view (0 without shadows)
  std::size_t resident_bytes = 0;       // of bytes, the resident step's buffers (optim/resident_step.h)
  std::string Describe() const;  // "2.31 GiB (180000 surfels at most, view 512 x 512, sun view 1024 x 1024)"
};

class Trainer {
 public:
  // scene_half_extent_m: half the side of the tile, the NDC unit of the novel cameras (targets, scene scale;
  // optim/multiscale.h); source_gsd_m: the images' GSD (kept for the callers; the novel cameras no longer read
  // it). Densifies with DefaultDensifyStrategy(options) (optim/densify.h).
  Trainer(std::vector<TrainingView> views, SceneModel model, const OptimiseOptions& options,
          double scene_half_extent_m, double source_gsd_m);
  // The same with another densification strategy (nullptr: none); options.densify is then not read.
  Trainer(std::vector<TrainingView> views, SceneModel model, const OptimiseOptions& options,
          double scene_half_extent_m, double source_gsd_m, std::unique_ptr<DensifyStrategy> densify);
  Trainer(Trainer&&) noexcept;
  Trainer& operator=(Trainer&&) noexcept;
  ~Trainer();

  // Adds views with fixed radiometry to the training set (paper, "Diffusion-based refinement": N_pseudo refined
  // views mixed with the N_original images). Each epoch then visits every extra view once and
  // round(original_weight N_original) original images (each once at 1, the paper's plain union; twice at 2; a
  // random subset below 1), in a shuffled order. Call before Step() and before LoadState().
  void SetExtraViews(std::vector<FixedRadiometryView> extra, double original_weight);
  const std::vector<FixedRadiometryView>& extra_views() const { return extra_; }

  // The plan for the current views and options (any backend). The constructor and SetExtraViews check it
  // against a device backend's memory: Error naming compute.gpu_memory_gb when it does not fit.
  DeviceMemoryPlan PlanDeviceMemory() const;

  // Runs the steps on `step` from now on (optim/resident_step.h: the surfels, their gradient and moments resident
  // in its memory; a device's, or the host's in the tests), or on the CPU again for nullptr (the resident state
  // copied back first). Needs GradientDensify or no densification; Error otherwise.
  void SetResidentStep(std::unique_ptr<ResidentStep> step);
  bool resident() const { return resident_ != nullptr; }

  StepStats Step();
  int iteration() const { return iteration_; }
  // The model; with a resident step, copied back from it first (a device-to-host copy of the surfels).
  const SceneModel& model() const;
  const std::vector<TrainingView>& views() const { return views_; }
  double depth_unit_m() const { return depth_unit_m_; }  // DepthUnitM of the model the trainer started from

  TrainerState SaveState() const;
  void LoadState(const TrainerState& state);

  // Renders view i as the model sees it (shadowed image formation), for quicklooks and PSNR.
  splat::Image<float> RenderView(int i) const;
  splat::AffineCamera SunCameraOf(int i) const;

 private:
  struct Grads;
  int NextView();
  splat::AffineCamera CameraOf(int i) const;
  splat::AffineCamera SunCameraFor(const splat::AffineCamera& cam, const Eigen::Vector3d& sun_dir) const;
  // The view of a step: its epoch index, whether it is an extra view (its radiometry held fixed: a copy), its
  // data, camera (with its offset) and the radiometry the step renders with.
  struct StepView {
    int index = 0;
    bool extra = false;
    const TrainingView* view = nullptr;
    splat::AffineCamera camera;
    splat::Radiometry fixed_radiometry;             // an extra view's
    splat::Radiometry* model_radiometry = nullptr;  // an original view's, in the model
    splat::Radiometry& radiometry() { return model_radiometry != nullptr ? *model_radiometry : fixed_radiometry; }
  };
  StepView BeginStep(StepStats* st);
  // Adam on the view's C, c, L_a (L_a clamped to [0, 1]) and camera offset; nothing for an extra view.
  void UpdateImageGroups(StepView& v, const Eigen::Matrix3d& gain, const Eigen::Vector3d& bias,
                         const Eigen::Vector3d& ambient, const Eigen::Vector2d& offset);
  double MeansLearningRate() const;  // the means' rate at this iteration (LearningRates::means_final_ratio)
  double TotalLoss(const StepStats& st, bool depth_on) const;
  void ApplySurfelStep(const Grads& g, bool geometry_only);
  StepStats ResidentStepOnce();
  // With a resident step: the surfels and the surfel groups' moments copied back into model_ and the groups
  // (the const members model() and SaveState() read them; the copy is the state's, not a change of it).
  void SyncFromResident() const;
  // The surfel groups in ResidentStep's order (kResidentGroups).
  std::array<AdamGroup*, 9> SurfelGroups();
  void CheckDeviceMemory() const;
  // The optimiser's groups under their checkpoint names, in the checkpoint's order: pairs of name and
  // AdamGroup* (const AdamGroup* for a const Self).
  template <typename Self>
  static auto NamedGroups(Self& self);

  std::vector<TrainingView> views_;
  std::vector<FixedRadiometryView> extra_;  // indices views_.size() + k in the epochs
  double original_weight_ = 1.0;
  SceneModel model_;
  OptimiseOptions opt_;
  double half_extent_;
  double depth_unit_m_ = 1.0;
  Rng rng_;
  int iteration_ = 0;
  std::vector<int> order_;
  int order_pos_ = 0;
  int initial_surfels_ = 0;
  AdamOptions adam_;
  AdamGroup means_, quats_, scales_, opacities_, features_;
  RefineOptimiser refine_;  // the refinement step's own moments (optim/multiscale.h)
  std::vector<AdamGroup> gains_, biases_, ambients_, offsets_;
  std::unique_ptr<DensifyStrategy> densify_;  // nullptr: no densification
  std::vector<double> loss_pixels_;           // per view: the weight of its loss's mean (mask sum, or H x W)
  std::unique_ptr<ResidentStep> resident_;    // nullptr: the step on the CPU
};

// The densification statistic of one view, ReferenceNdcGrad, is in densify_math.h.

// One NDC unit of altitude for the distortion: half the range between the kDepthUnitPercentile and 1 -
// kDepthUnitPercentile quantiles of the surfels' altitudes (robust to a few outliers), at least kMinDepthUnitM.
inline constexpr double kDepthUnitPercentile = 0.01;
inline constexpr double kMinDepthUnitM = 1.0;  // a flat tile still gets a metre-scale unit
double DepthUnitM(const splat::RowsOf<float, 3>& means_in_tile);

// PSNR of a (clamped to [0, 1]) against b over the mask's pixels (all when null), dB; 99 dB when they are equal.
double Psnr(const splat::Image<float>& a, const splat::Image<float>& b, const splat::Image<float>* mask = nullptr);

}  // namespace satsplat::optim
