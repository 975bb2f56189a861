#pragma once
// The geometric terms of one camera (docs/architecture.md, "The optimisation (src/optim) and the tile job
// (jobs)"): a render of altitude, alpha, normals and distortion; normal consistency, distortion (along the ray,
// in NDC when OptimiseOptions::distortion_ndc) and the Pearson depth term against a relative depth map; their
// weighted sum backpropagated to the surfels. The training view's regularisers and the multi-scale refinement
// step (optim/multiscale.h) both use it.

#include <Eigen/Core>

#include "optim/losses.h"
#include "optim/trainer.h"
#include "splat/rasterizer.h"
#include "splat/surfels.h"

namespace satsplat::optim {

// Weights of the terms; a term of weight <= 0 is not evaluated.
struct GeometryWeights {
  double norm = 0, dist = 0, depth = 0;
};

// The terms' unweighted values (0 for a term not evaluated).
struct GeometryLosses {
  double norm = 0, dist = 0, depth = 0;
};

// Returns the weighted sum of the terms on `cam` over `mask` (nullptr: all pixels); the depth term needs
// `mono_depth` (nullptr or empty: left out). Adds the sum's gradient with respect to the surfels into
// *grad_surfels (sized like `surfels`) and, when grad_offset is not null, with respect to the camera's b into
// *grad_offset; writes the values into *losses when not null. Reads opt.normalise_altitude and
// opt.distortion_ndc; depth_unit_m is DepthUnitM of the model the optimisation started from.
double GeometryTerms(const splat::Surfels<float>& surfels, const splat::AffineCamera& cam,
                     const OptimiseOptions& opt, double depth_unit_m, const GeometryWeights& weights,
                     const Image<float>* mono_depth, const Image<float>* mask, splat::Surfels<float>* grad_surfels,
                     Eigen::Vector2d* grad_offset, GeometryLosses* losses);

}  // namespace satsplat::optim
