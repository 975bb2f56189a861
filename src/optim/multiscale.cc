#include "optim/multiscale.h"

#include "optim/geometry_terms.h"
#include "optim/losses.h"

namespace satsplat::optim {

bool RefinementEnabled(const OptimiseOptions& options) {
  const LossWeights& w = options.weights;
  return options.multiscale && (w.refine_norm > 0 || w.refine_dist > 0 || w.refine_ent > 0);
}

splat::AffineCamera SampleNovelCamera(const MultiscaleOptions& m, double half_extent_m, double target_altitude_m,
                                    double source_gsd_m, Rng* rng) {
  const double grid[3] = {-m.target_grid, 0.0, m.target_grid};
  const double y = grid[rng->Integer(0, 2)] * 2 * half_extent_m;
  const double x = grid[rng->Integer(0, 2)] * 2 * half_extent_m;
  const double zoom = rng->Uniform(m.zoom_min, m.zoom_max);
  const double elevation_deg = rng->Uniform(m.elevation_min_deg, m.elevation_max_deg);
  const double azimuth_deg = rng->Uniform(0, 360);
  return geo::NovelCamera(Eigen::Vector3d(x, y, target_altitude_m), azimuth_deg, elevation_deg, zoom,
                          1.0 / source_gsd_m, m.image_size, m.image_size);
}

double RefineLoss(const splat::Surfels<float>& surfels, const splat::AffineCamera& cam,
                  const OptimiseOptions& options, double depth_unit_m, splat::Surfels<float>* grad) {
  const LossWeights& w = options.weights;
  double l = GeometryTerms(surfels, cam, options, depth_unit_m, {w.refine_norm, w.refine_dist, 0.0}, nullptr,
                           nullptr, grad, nullptr, nullptr);
  if (w.refine_ent > 0) {
    Eigen::VectorXf go;
    l += w.refine_ent * OpacityEntropyLoss<float>(surfels.opacity_logits, &go);
    grad->opacity_logits += float(w.refine_ent) * go;
  }
  return l;
}

}  // namespace satsplat::optim
