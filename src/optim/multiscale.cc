#include "optim/multiscale.h"

#include "optim/geometry_terms.h"
#include "optim/losses.h"
#include "optim/model.h"

namespace satsplat::optim {

bool RefinementEnabled(const OptimiseOptions& options) {
  const LossWeights& w = options.weights;
  return options.multiscale && (w.refine_norm > 0 || w.refine_dist > 0 || w.refine_ent > 0);
}

double NovelSceneScale(const MultiscaleOptions& m, double half_extent_m) {
  return double(m.image_size) / (2.0 * half_extent_m);
}

splat::AffineCamera SampleNovelCamera(const MultiscaleOptions& m, double half_extent_m, double target_altitude_m,
                                      Rng* rng) {
  const double grid[3] = {-m.target_grid, 0.0, m.target_grid};
  const double y = grid[rng->Integer(0, 2)] * half_extent_m;
  const double x = grid[rng->Integer(0, 2)] * half_extent_m;
  const double zoom = rng->Uniform(m.zoom_min, m.zoom_max);
  const double elevation_deg = rng->Uniform(m.elevation_min_deg, m.elevation_max_deg);
  const double azimuth_deg = rng->Uniform(0, 360);
  return geo::NovelCamera(Eigen::Vector3d(x, y, target_altitude_m), azimuth_deg, elevation_deg, zoom,
                          NovelSceneScale(m, half_extent_m), m.image_size, m.image_size);
}

namespace {

// L_refine's value and gradient (written into *g, sized here), and the surfels its geometric terms reach.
double RefineLossAndReach(const splat::Surfels<float>& surfels, const splat::AffineCamera& cam,
                          const OptimiseOptions& options, double depth_unit_m, splat::Surfels<float>* g,
                          std::vector<char>* reached) {
  const LossWeights& w = options.weights;
  g->Resize(surfels.size(), surfels.channels());
  g->SetZero();
  double l = GeometryTerms(surfels, cam, options, depth_unit_m, {w.refine_norm, w.refine_dist, 0.0}, nullptr,
                           nullptr, g, nullptr, nullptr);
  *reached = ReachedSurfels(*g);
  if (w.refine_ent > 0) {
    const std::vector<char> all(std::size_t(surfels.size()), 1);
    l += w.refine_ent * AddReachedOpacityEntropy(w.refine_ent, surfels.opacity_logits,
                                                 options.refine.entropy_all ? all : *reached, &g->opacity_logits);
  }
  return l;
}

}  // namespace

double RefineLoss(const splat::Surfels<float>& surfels, const splat::AffineCamera& cam,
                  const OptimiseOptions& options, double depth_unit_m, splat::Surfels<float>* grad) {
  std::vector<char> reached;
  splat::Surfels<float> g;
  const double l = RefineLossAndReach(surfels, cam, options, depth_unit_m, &g, &reached);
  AddSurfels(g, grad);
  return l;
}

double RefineStep(const splat::AffineCamera& cam, const OptimiseOptions& options, double depth_unit_m,
                  double means_lr, const AdamOptions& adam, RefineOptimiser* opt, splat::Surfels<float>* surfels) {
  splat::Surfels<float>& s = *surfels;
  splat::Surfels<float> g;
  std::vector<char> reached;
  const double l = RefineLossAndReach(s, cam, options, depth_unit_m, &g, &reached);
  const std::size_t n = std::size_t(s.size());
  opt->means.learning_rate = means_lr;
  opt->quats.learning_rate = options.lr.rotations;
  opt->scales.learning_rate = options.lr.scales;
  opt->opacities.learning_rate = options.lr.opacities;
  opt->means.UpdateRows(s.means_in_tile.data(), g.means_in_tile.data(), n, 3, reached, adam);
  opt->quats.UpdateRows(s.quats.data(), g.quats.data(), n, 4, reached, adam);
  opt->scales.UpdateRows(s.log_scales.data(), g.log_scales.data(), n, 2, reached, adam);
  // With the entropy on every surfel, every opacity takes the step; the geometry only where the view reaches.
  const bool all_opacities = options.refine.entropy_all && options.weights.refine_ent > 0;
  opt->opacities.UpdateRows(s.opacity_logits.data(), g.opacity_logits.data(), n, 1,
                            all_opacities ? std::vector<char>(n, 1) : reached, adam);
  return l;
}

}  // namespace satsplat::optim
