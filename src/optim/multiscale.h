#pragma once
// The multi-scale geometric refinement step (paper section "Multi-scale geometric refinement";
// docs/architecture.md, "The optimisation (src/optim) and the tile job (jobs)"): after each training step, one
// more step of L_refine = refine_norm L_norm + refine_dist L_dist + refine_ent L_ent on a novel camera from the
// paper's sampler, an Adam step on the surfels' geometry with its own moments (RefineStep, RefineOptimiser in
// optim/trainer.h), or folded into the training step (MultiscaleOptions::own_step).

#include "geo/affine.h"
#include "optim/adam.h"
#include "optim/trainer.h"
#include "splat/surfels.h"
#include "util/rng.h"

namespace satsplat::optim {

// Whether the options ask for the refinement step: multiscale and a positive weight in L_refine.
bool RefinementEnabled(const OptimiseOptions& options);

// The paper's novel camera in the tile's NDC (MultiscaleOptions): target (x, y) = (i, j) target_grid
// half_extent_m with i, j in {-1, 0, 1} (the paper's {-0.25, 0, 0.25}^2), at target_altitude_m; azimuth ~
// U(0, 360) deg, elevation ~ U(elevation_min_deg, elevation_max_deg), zoom s ~ U(zoom_min, zoom_max) relative
// to the scene scale sigma = image_size / (2 half_extent_m) pixels per metre (the scale at which the tile fills
// the novel image); an image_size x image_size image. So a nadir view covers a square of side 2 half_extent_m / s
// around its target, an oblique one stretches 1 / sin(elevation) times that along its azimuth. Draws from `rng`
// in this order (part of every run's reproducible sequence): the target's y cell, its x cell, zoom, elevation,
// azimuth.
splat::AffineCamera SampleNovelCamera(const MultiscaleOptions& m, double half_extent_m, double target_altitude_m,
                                      Rng* rng);

// The scene scale sigma of the novel cameras, pixels per metre: image_size / (2 half_extent_m).
double NovelSceneScale(const MultiscaleOptions& m, double half_extent_m);

// L_refine of `surfels` on `cam` (all pixels): returns its value and adds its gradient with respect to the
// surfels into *grad (sized like `surfels`): normal consistency and distortion, and the opacity entropy on every
// surfel (MultiscaleOptions::entropy_all, the paper's sum over all Gaussians) or on the surfels those two reach
// (AddReachedOpacityEntropy, optim/geometry_terms.h). depth_unit_m as for GeometryTerms.
double RefineLoss(const splat::Surfels<float>& surfels, const splat::AffineCamera& cam,
                  const OptimiseOptions& options, double depth_unit_m, splat::Surfels<float>* grad);

// One refinement step on `cam`: L_refine's gradient (RefineLoss), then an Adam step of `opt`'s groups on the
// reached surfels (ReachedSurfels of the geometric terms' gradient; every opacity with entropy_all), means at
// means_lr (the main step's current, decayed rate)
// and the other groups at their own rates. Returns L_refine.
double RefineStep(const splat::AffineCamera& cam, const OptimiseOptions& options, double depth_unit_m,
                  double means_lr, const AdamOptions& adam, RefineOptimiser* opt, splat::Surfels<float>* surfels);

}  // namespace satsplat::optim
