#pragma once
// Shadow-guided generative refinement (paper sections "Shadow-guided generative refinement", "Diffusion-based
// refinement", "Loss functions and optimization", "Implementation"; docs/architecture.md, "The refine stage"):
// the pieces of one refinement cycle that the tile job's refine stage (jobs/stages/refine.cc) strings
// together with its files:
//   1. pseudo views from the sampler (refine/sampler.h);
//   2. each rendered as a shadow-cast image from the modified Gaussians (colours C a + c of a reference colour
//      space folded into the albedo, then C = I, c = 0; RenderPseudoInput), written as the worker's input;
//   3. refined by the worker (worker::WorkerClient::Refine) with the paper's prompt (kPaperPrompt);
//   4. the refined views, each with its camera and sun camera, mixed with the original images to fine-tune the
//      model with the trainer (optim::Trainer::SetExtraViews), under CycleOptions: depth prior and shadow
//      entropy off, the lower means learning rate, densification from 2,000 every 2,000 iterations.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "io/raster.h"
#include "optim/model.h"
#include "optim/trainer.h"
#include "refine/sampler.h"
#include "splat/image_formation.h"
#include "worker/client.h"
#include "worker/files.h"

namespace satsplat::refine {

// The prompt of the diffusion refinement (paper, "Diffusion-based refinement", the prompt box), verbatim.
inline constexpr const char* kPaperPrompt =
    "Restored satellite photo, 8k ultra-sharp resolution. Strictly rectilinear architectural lines and cleaner "
    "textures. Zero vehicles, empty roads, and vacant parking lots. Razor-sharp facades. Crisp building "
    "boundaries. Google Earth style. Pitch black background for no-data areas, zero atmospheric haze, no sky, no "
    "clouds. Clean and smooth but crisp surfaces. Shadows are perfectly linear and semi-transparent. Maintain "
    "consistent radiometric exposure and original lighting levels from the input. Zero sensor noise, "
    "anti-aliased urban concrete. Strictly aligned with input geometry.";

// The paper's schedule (Implementation): 5 refinement cycles of 10,000 iterations on 180 pseudo views.
inline constexpr int kPaperCycles = 5;
inline constexpr int kPaperIterationsPerCycle = 10000;
inline constexpr int kPaperPseudoViews = 180;
// The most cycles refine.cycles accepts (a typo guard; the refine stage lists this many cycle folders as its
// state, removed when the job is discarded).
inline constexpr int kMaxCycles = 100;
// Densification in the refine stage starts at iteration 2,000 and runs every 2,000 iterations (Implementation).
inline constexpr int kPaperDensifyStart = 2000;
inline constexpr int kPaperDensifyEvery = 2000;
// The means learning rate: the paper lowers it from 2.5e-2 (geometric stage) to 1e-2 (refine stage), a factor
// 0.4, in its normalised units. satsplat's geometric stage starts at 1e-2 m (optim::LearningRates::means), so
// the refine stage starts at 0.4 x 1e-2 = 4e-3 m.
inline constexpr double kPaperMeansLrRatio = 1e-2 / 2.5e-2;
inline constexpr double kDefaultMeansLrM = kPaperMeansLrRatio * 1e-2;
// How often each original image appears per epoch relative to each pseudo view: 1, the plain union of the
// N_pseudo refined views and the N_original images that the paper mixes ("Diffusion-based refinement"; it does
// not give a ratio).
inline constexpr double kDefaultMixRatio = 1.0;
// The colour space of the pseudo views: "mean" of the images' C, c and L_a (the paper folds "the corresponding
// camera" C a + c into the colours but a novel camera has none; the mean keeps no image's gain or haze).
inline constexpr const char* kMeanColourReference = "mean";

struct RefineOptions {
  bool enabled = true;
  int cycles = kPaperCycles;
  int iterations = kPaperIterationsPerCycle;  // per cycle
  int pseudo_views = kPaperPseudoViews;       // per cycle
  // The worker's command line (worker::SplitCommand); empty: the in-tree classical worker of this executable.
  std::string worker;
  std::string model_dir;  // the worker's model folder ("" for none); must exist
  double request_timeout_s = worker::kDefaultRequestTimeoutSeconds;
  double mix_ratio = kDefaultMixRatio;
  std::string colour_reference = kMeanColourReference;  // "mean" or an image's name
  double lr_means = kDefaultMeansLrM;                   // metres per step at a cycle's start
  int densify_start = kPaperDensifyStart;
  int densify_every = kPaperDensifyEvery;
  // The multi-scale geometric refinement step per iteration: the paper performs it in the geometric stage
  // ("Loss functions and optimization"), not here; true adds it to the refine stage too.
  bool multiscale = false;
  SamplerOptions sampler;  // its fields are keys of refine.* itself (refine.zoom_min, ...)
  // OptionError naming the field as its configuration key under refine. (util/options.h).
  void Check() const;
};

// The trainer's options for a refinement cycle from the geometric stage's: iterations per cycle, no depth
// prior, no shadow entropy (lambda_shadow = 0), the means learning rate lr_means, densification from
// densify_start every densify_every until the cycle's end (the trainer never densifies at a run's last iteration:
// the paper's 10,000-iteration cycle densifies at 2,000, ..., 8,000), the multi-scale step as options.multiscale.
optim::OptimiseOptions CycleOptions(const optim::OptimiseOptions& geometric, const RefineOptions& options);

// The reference colour space: kMeanColourReference (mean C, c, L_a over the images) or the named image's.
// Error naming the reference when no image has that name.
splat::Radiometry ReferenceRadiometry(const optim::SceneModel& model,
                                      const std::vector<optim::TrainingView>& views, const std::string& reference);

// The paper's modified Gaussians: albedo a replaced by C a + c of `reference` (clamped to [0, 1]).
splat::Surfels<float> ModifiedSurfels(const splat::Surfels<float>& surfels, const splat::Radiometry& reference);

// The shadow-cast image of the pseudo view from the modified Gaussians with C = I, c = 0 and the reference's
// ambient L_a, with the sun camera of the view's sun (paper, "Novel View Sampling"): a 4-band image (RGB clamped
// to [0, 1], then alpha), the worker protocol's input.
io::Image RenderPseudoInput(const splat::Surfels<float>& surfels, const splat::Radiometry& reference,
                            const PseudoViewSpec& view, const optim::OptimiseOptions& options);

// A refined pseudo view as a training view with fixed radiometry: the refined RGB as target, the input's
// coverage (alpha >= worker::kHoleAlpha) as mask, the view's camera and sun. Training through `reference`
// (C, c, L_a held) renders the same image as the modified Gaussians under C = I, c = 0, up to c (1 - alpha)
// where a pixel is partly covered, and keeps one albedo for the pseudo views and the images.
optim::FixedRadiometryView PseudoTrainingView(const PseudoViewSpec& view, const io::Image& input,
                                              const io::Image& refined, const splat::Radiometry& reference);

// The noise seed of the worker's refine request for a view (the sampler's view seed).
std::uint64_t WorkerSeed(std::uint64_t seed, int cycle, int view);

}  // namespace satsplat::refine
