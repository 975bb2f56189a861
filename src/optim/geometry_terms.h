#pragma once
// The geometric terms of one camera (docs/architecture.md, "The optimisation (src/optim) and the tile job
// (jobs)"): a render of altitude, alpha, normals and distortion; normal consistency, distortion (along the ray,
// in NDC when OptimiseOptions::distortion_ndc) and the Pearson depth term against a relative depth map; their
// weighted sum backpropagated to the surfels. The training view's regularisers and the multi-scale refinement
// step (optim/multiscale.h) both use it.

#include <Eigen/Core>
#include <vector>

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

inline bool AnyGeometryTerm(const GeometryWeights& w) { return w.norm > 0 || w.dist > 0 || w.depth > 0; }

// What the terms read from a render: the raw altitude blend (depth, DepthMeasure::kAltitude), alpha, normals and
// distortion, no features.
splat::RenderOptions GeometryRenderOptions();

// The terms on the outputs of a render that already ran (`out` holds depth, alpha, normal and distortion as
// GeometryRenderOptions asks; features may be there too): returns their weighted sum and adds its gradient with
// respect to those outputs into *output_grads (images allocated where empty). GeometryTerms is this between a
// render and its backward. The trainer calls it on the training view's main render itself, so that one forward
// and one backward serve the image and the geometric terms, as 2DGS renders all its outputs in one pass.
template <typename T>
double GeometryTermsOnOutputs(const splat::RenderOutputs<T>& out, const splat::AffineCamera& cam,
                              const OptimiseOptions& opt, double depth_unit_m, const GeometryWeights& weights,
                              const NonDeduced<Image<T>>* mono_depth, const NonDeduced<Image<T>>* mask,
                              splat::OutputGrads<T>* output_grads, GeometryLosses* losses);

// Returns the weighted sum of the terms on `cam` over `mask` (nullptr: all pixels); the depth term needs
// `mono_depth` (nullptr or empty: left out). Adds the sum's gradient with respect to the surfels into
// *grad_surfels (sized like `surfels`) and, when grad_offset is not null, with respect to the camera's b into
// *grad_offset; writes the values into *losses when not null. Reads opt.normalise_altitude and
// opt.distortion_ndc; depth_unit_m is DepthUnitM of the model the optimisation started from.
// Instantiated for float (the trainer) and double (the end-to-end gradient check, tests/optim).
template <typename T>
double GeometryTerms(const splat::Surfels<T>& surfels, const splat::AffineCamera& cam, const OptimiseOptions& opt,
                     double depth_unit_m, const GeometryWeights& weights, const NonDeduced<Image<T>>* mono_depth,
                     const NonDeduced<Image<T>>* mask, NonDeduced<splat::Surfels<T>>* grad_surfels,
                     Eigen::Vector2d* grad_offset, GeometryLosses* losses);

// The surfels a step's terms reach: 1 for the rows of `grad` with a non-zero entry (means, rotation, scales,
// opacity or features), 0 for the others (outside the view, occluded, or zero weight).
std::vector<char> ReachedSurfels(const splat::Surfels<float>& grad);

// The opacity entropy L_ent (OpacityEntropyLoss, the mean over all surfels) as a regulariser of one step: returns
// its value and adds weight dL_ent/dl into (*grad_logits)[i] for the reached surfels only. Adam divides each
// element's step by its own gradient's magnitude, so the entropy's 1 / N gradient alone, on a surfel no image
// or geometric term of the step reaches, moved its logit by the full opacity rate (7.5e-2) towards 0 or 1 at
// every step: the ground candidates' upper layer at 0.3 (photogrammetry/dsm_to_surfels.h) was pruned within
// ~60 iterations whatever the images said. On a reached surfel Adam sees the sum of the terms, as the paper's
// single backward per step gives it. satsplat's reading of the paper's L_ent under Adam.
double AddReachedOpacityEntropy(double weight, const Eigen::VectorXf& logits, const std::vector<char>& reached,
                                Eigen::VectorXf* grad_logits);

}  // namespace satsplat::optim
