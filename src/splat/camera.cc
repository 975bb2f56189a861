#include "splat/camera.h"

#include <Eigen/Geometry>
#include <stdexcept>
#include <string>

namespace satsplat::splat {
namespace {

// Check() calls W rank-deficient when |w1 x w2| <= kRankTolerance |W|^2: the test is scale-free, and real
// cameras are far from it (a nadir view with square pixels has |w1 x w2| / |W|^2 = 1/2).
constexpr double kRankTolerance = 1e-12;

}  // namespace

Eigen::Vector3d AffineCamera::ViewDirection() const {
  Eigen::Vector3d d = W.row(0).transpose().cross(W.row(1).transpose());
  const double n = d.norm();
  if (!(n > 0)) throw std::invalid_argument("splat::AffineCamera: W has rank < 2 or is not finite");
  d /= n;
  return d.z() > 0 ? -d : d;
}

void AffineCamera::Check() const {
  if (width <= 0 || height <= 0) {
    throw std::invalid_argument("splat::AffineCamera: empty image " + std::to_string(width) + "x" +
                                std::to_string(height));
  }
  if (!W.allFinite() || !b.allFinite()) throw std::invalid_argument("splat::AffineCamera: non-finite W or b");
  const Eigen::Vector3d cross = W.row(0).transpose().cross(W.row(1).transpose());
  if (!(cross.norm() > kRankTolerance * W.squaredNorm())) {
    throw std::invalid_argument("splat::AffineCamera: W has rank < 2");
  }
}

}  // namespace satsplat::splat
