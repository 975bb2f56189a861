#pragma once
// The affine camera, the one camera type of satsplat: src/geo fits it to an RPC and builds novel cameras,
// src/splat renders through it, src/optim trains with it.

#include <Eigen/Core>

namespace satsplat::splat {

// pixel = W p + b maps a point p of the tile frame (x east, y north, z up; metres) to the continuous pixel
// coordinate (col, row) of the image, in the RPC convention: the centre of the first pixel is at (0, 0) and
// pixel (col, row) is evaluated at exactly (col, row) (docs/architecture.md, "Frames, units and conventions").
// The image is width x height pixels.
struct AffineCamera {
  Eigen::Matrix<double, 2, 3> W = Eigen::Matrix<double, 2, 3>::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  int width = 0;
  int height = 0;

  // Pixel of a tile-frame point.
  Eigen::Vector2d Project(const Eigen::Vector3d& p_tile) const { return W * p_tile + b; }
  // Unit viewing direction d: the null direction of W, normalised (w1 x w2), flipped so that d.z < 0, i.e. from
  // the camera into the scene. Throws std::invalid_argument when W has rank < 2 (w1 x w2 = 0) or is not finite.
  Eigen::Vector3d ViewDirection() const;
  // Depth d . p along the viewing direction; larger is further from the camera.
  double Depth(const Eigen::Vector3d& p_tile) const { return ViewDirection().dot(p_tile); }
  // Throws std::invalid_argument for an empty image, a non-finite W or b, or a rank-deficient W.
  void Check() const;
};

// The same camera in another frame of the same axes: a frame whose origin lies at `to_origin` instead of
// `from_origin` (both in one outer frame, e.g. UTM + height), so p_from = p_to + (to_origin - from_origin) and
// only b changes: b_to = b + W (to_origin - from_origin).
inline AffineCamera MovedToFrame(const AffineCamera& camera, const Eigen::Vector3d& from_origin,
                                 const Eigen::Vector3d& to_origin) {
  AffineCamera out = camera;
  out.b += camera.W * (to_origin - from_origin);
  return out;
}

}  // namespace satsplat::splat
