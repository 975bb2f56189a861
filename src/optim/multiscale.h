#pragma once
// The multi-scale geometric refinement step (paper section "Multi-scale geometric refinement";
// docs/architecture.md, "The optimisation (src/optim) and the tile job (jobs)"): after each training step, one
// more step of L_refine = refine_norm L_norm + refine_dist L_dist + refine_ent L_ent on a novel camera from the
// paper's sampler. The trainer takes the Adam step on the surfels' geometry.

#include "geo/affine.h"
#include "optim/trainer.h"
#include "splat/surfels.h"
#include "util/rng.h"

namespace satsplat::optim {

// Whether the options ask for the refinement step: multiscale and a positive weight in L_refine.
bool RefinementEnabled(const OptimiseOptions& options);

// The paper's novel camera: target (x, y) on {-target_grid, 0, target_grid}^2 times the tile's side
// (2 half_extent_m), at target_altitude_m; azimuth ~ U(0, 360) deg, elevation ~ U(elevation_min_deg,
// elevation_max_deg), zoom ~ U(zoom_min, zoom_max); scene scale 1 / source_gsd_m pixels per metre; an
// image_size x image_size image. Draws from `rng` in this order (part of every run's reproducible sequence):
// the target's y cell, its x cell, zoom, elevation, azimuth.
splat::AffineCamera SampleNovelCamera(const MultiscaleOptions& m, double half_extent_m, double target_altitude_m,
                                    double source_gsd_m, Rng* rng);

// L_refine of `surfels` on `cam` (all pixels): returns its value and adds its gradient with respect to the
// surfels into *grad (sized like `surfels`). depth_unit_m as for GeometryTerms.
double RefineLoss(const splat::Surfels<float>& surfels, const splat::AffineCamera& cam,
                  const OptimiseOptions& options, double depth_unit_m, splat::Surfels<float>* grad);

}  // namespace satsplat::optim
