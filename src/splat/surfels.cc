#include "splat/surfels.h"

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

}  // namespace satsplat::splat
