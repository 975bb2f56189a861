#include "splat/surfels.h"

#include <Eigen/Geometry>
#include <stdexcept>
#include <string>

namespace satsplat::splat {

template <typename T>
void Surfels<T>::Resize(int count, int channels) {
  means_in_tile.resize(count, 3);
  quats.resize(count, 4);
  log_scales.resize(count, 2);
  opacity_logits.resize(count);
  features.resize(count, channels);
}

template <typename T>
void Surfels<T>::SetZero() {
  means_in_tile.setZero();
  quats.setZero();
  log_scales.setZero();
  opacity_logits.setZero();
  features.setZero();
}

template <typename T>
void Surfels<T>::Check() const {
  const Eigen::Index n = means_in_tile.rows();
  if (quats.rows() != n || log_scales.rows() != n || opacity_logits.rows() != n || features.rows() != n) {
    throw std::invalid_argument(
        "splat::Surfels: attribute arrays disagree in length (means " + std::to_string(n) + ", quats " +
        std::to_string(quats.rows()) + ", log_scales " + std::to_string(log_scales.rows()) + ", opacity_logits " +
        std::to_string(opacity_logits.rows()) + ", features " + std::to_string(features.rows()) + ")");
  }
  if (!means_in_tile.allFinite() || !quats.allFinite() || !log_scales.allFinite() || !opacity_logits.allFinite() ||
      !features.allFinite()) {
    throw std::invalid_argument("splat::Surfels: non-finite parameter value");
  }
}

template struct Surfels<float>;
template struct Surfels<double>;

Eigen::Vector3d AffineCamera::ViewDirection() const {
  const Eigen::Vector3d w1 = W.row(0).transpose();
  const Eigen::Vector3d w2 = W.row(1).transpose();
  Eigen::Vector3d d = w1.cross(w2).normalized();
  if (d.z() > 0) d = -d;
  return d;
}

void AffineCamera::Check() const {
  if (width <= 0 || height <= 0) {
    throw std::invalid_argument("splat::AffineCamera: empty image " + std::to_string(width) + "x" +
                                std::to_string(height));
  }
  if (!W.allFinite() || !b.allFinite()) throw std::invalid_argument("splat::AffineCamera: non-finite W or b");
  const Eigen::Vector3d cross = W.row(0).transpose().cross(W.row(1).transpose());
  if (!(cross.norm() > 1e-12 * W.squaredNorm())) {
    throw std::invalid_argument("splat::AffineCamera: W has rank < 2");
  }
}

}  // namespace satsplat::splat
