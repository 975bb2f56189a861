#pragma once
// Densification behind a small strategy interface (docs/architecture.md, "The optimisation (src/optim) and the
// tile job (jobs)"): the trainer calls a strategy around the training view's backward pass, to collect the
// statistics it decides on, and at the end of every iteration, where it may clone, split and prune surfels
// together with the optimiser moments that follow them row by row. GradientDensify is satsplat's strategy
// (3DGS's adaptive density control with the paper's opacities).

#include <memory>
#include <vector>

#include "optim/adam.h"
#include "optim/densify_math.h"
#include "optim/trainer.h"
#include "splat/rasterizer.h"
#include "splat/surfels.h"
#include "util/rng.h"

namespace satsplat::optim {

// What the training step reports after the training view's backward pass.
struct BackwardInfo {
  int view = 0;              // index of the training view
  double loss_pixels = 1.0;  // the weight of the view's loss's mean (its mask's sum, or W x H)
};

// An optimiser group whose moments follow the surfels row by row, `width` values per surfel.
struct SurfelMoments {
  AdamGroup* group = nullptr;
  int width = 0;
};

// What a strategy may change at the end of an iteration: the surfels and their moments (a densification
// selects and appends both alike), with the trainer's random generator for random placements.
struct DensifyTarget {
  splat::Surfels<float>* surfels = nullptr;
  std::vector<SurfelMoments> moments;
  int initial_surfels = 0;  // the count the optimisation started from
  Rng* rng = nullptr;
  // The run's last iteration: a strategy changes no surfels there (3DGS's densify_until_iter is exclusive), since
  // what it split or cloned would leave the run untrained (a refine cycle densifies "until its end").
  bool last_iteration = false;
};

class DensifyStrategy {
 public:
  virtual ~DensifyStrategy() = default;
  // Before the training view's backward pass over `surfels` surfels: the statistics the pass accumulates
  // (sized to `surfels`), or nullptr for none.
  virtual splat::DensifyStats* BeforeBackward(int surfels) = 0;
  // After that pass, which filled what BeforeBackward returned.
  virtual void AfterBackward(const BackwardInfo& info) = 0;
  // At the end of an iteration, after all its optimiser steps; `iteration` counts the iterations done (1 after
  // the first).
  virtual void StepEnd(int iteration, const DensifyTarget& target) = 0;
  // Drops the statistics collected so far (the trainer calls it on loading a checkpoint, which holds none).
  virtual void Reset(int surfels) = 0;
};

// Every `every` iterations in [start, stop], except the run's last: prunes surfels below prune_opacity; of the
// others, those whose mean ReferenceNdcGrad over the views that saw them exceeds grad_threshold grow while the
// count stays under max_growth x the initial count. A surfel whose largest scale exceeds split_scale_m is replaced
// by two children offset by draws from its own tangent-plane Gaussian, with scales / split_scale_divisor; a
// smaller one is cloned. Both of a pair get SplitOpacity of the original's opacity; new surfels start with zero
// moments. Statistics cover one interval: they restart at every multiple of `every`.
class GradientDensify final : public DensifyStrategy {
 public:
  explicit GradientDensify(const DensifyOptions& options) : opt_(options) {}

  splat::DensifyStats* BeforeBackward(int surfels) override;
  void AfterBackward(const BackwardInfo& info) override;
  void StepEnd(int iteration, const DensifyTarget& target) override;
  void Reset(int surfels) override { stats_.Reset(surfels); }

  // Accumulated ReferenceNdcGrad per surfel and the number of views that saw it, this interval.
  const splat::DensifyStats& stats() const { return stats_; }

 private:
  void Densify(const DensifyTarget& target);

  DensifyOptions opt_;
  splat::DensifyStats stats_;       // accumulated ReferenceNdcGrad per surfel, and the views' count
  splat::DensifyStats view_stats_;  // one view's raw statistics (pixels)
};

// What one densification does with the surfels, in index order: `keep` the rows that stay in place (the clone
// originals among them), `clone` those copied, `split` those replaced by two children. DensifyCandidate and the
// growth cap (densify_math.h) over `surfels` with the interval's statistics; `cap` = max_growth x the initial
// count. GradientDensify's selection, and the reference of the device's (densify_kernels.h).
struct DensifySelection {
  std::vector<int> keep, clone, split;
};
DensifySelection SelectForDensify(const splat::Surfels<float>& surfels, const splat::DensifyStats& stats,
                                  const DensifyOptions& options, long long cap);
DensifyRule DensifyRuleOf(const DensifyOptions& options);

// The trainer's strategy for `options`: GradientDensify on options.densification when options.densify, else
// none (nullptr).
std::unique_ptr<DensifyStrategy> DefaultDensifyStrategy(const OptimiseOptions& options);

}  // namespace satsplat::optim
