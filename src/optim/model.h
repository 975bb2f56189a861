#pragma once
// The scene model that the optimisation trains: surfels plus per-image radiometry (paper eq. image_formation:
// C, c, L_a) and an optional per-image 2D camera translation; and the operations densification needs.

#include <Eigen/Core>
#include <vector>

#include "splat/image_formation.h"
#include "splat/surfels.h"

namespace satsplat::optim {

struct SceneModel {
  splat::Surfels<float> surfels;
  std::vector<splat::Radiometry> radiometry;       // per training image
  std::vector<Eigen::Vector2d> camera_offsets_px;  // per training image, added to b
};

// Surfels `rows` of `in`, in that order.
template <typename T>
splat::Surfels<T> SelectSurfels(const splat::Surfels<T>& in, const std::vector<int>& rows);
// Appends `more` to `out` (same channel count).
template <typename T>
void AppendSurfels(const splat::Surfels<T>& more, splat::Surfels<T>* out);

// Adds `more` to `sum` element by element (gradients of the same surfels; same shapes).
template <typename T>
void AddSurfels(const splat::Surfels<T>& more, splat::Surfels<T>* sum) {
  sum->means_in_tile += more.means_in_tile;
  sum->quats += more.quats;
  sum->log_scales += more.log_scales;
  sum->opacity_logits += more.opacity_logits;
  sum->features += more.features;
}

// Opacity of each of the two surfels that replace one of opacity alpha so that the pair blends like the
// original along a ray (Rota Bulo et al. 2024; paper section "Gaussian densification"): 1 - sqrt(1 - alpha).
inline double SplitOpacity(double alpha) { return 1.0 - std::sqrt(std::max(0.0, 1.0 - alpha)); }

inline double Sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }
inline double Logit(double p) { return std::log(p / (1.0 - p)); }

}  // namespace satsplat::optim
