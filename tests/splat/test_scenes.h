#pragma once
// Random scenes and cameras shared by the splat tests.

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <random>

#include "splat/surfels.h"

namespace satsplat::splat::testing {

// A near-nadir affine camera with some skew and obliquity: about 1 m per pixel, rows pointing south.
inline AffineCamera TestCamera(int width, int height) {
  AffineCamera cam;
  cam.W << 1.0, 0.08, 0.25, 0.05, -0.97, 0.35;
  cam.b = Eigen::Vector2d(0.5 * width, 0.5 * height);
  cam.width = width;
  cam.height = height;
  return cam;
}

// Tile-frame point that the camera puts at pixel (col, row) at altitude z.
inline Eigen::Vector3d PointAtPixel(const AffineCamera& cam, double col, double row, double z) {
  Eigen::Matrix3d B;
  B.topRows<2>() = cam.W;
  B.row(2) = Eigen::RowVector3d(0, 0, 1);
  return B.inverse() * Eigen::Vector3d(col - cam.b.x(), row - cam.b.y(), z);
}

inline Eigen::Vector4d QuatFromRotation(const Eigen::Matrix3d& R) {
  const Eigen::Quaterniond q(R);
  return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
}

struct SceneOptions {
  int count = 60;
  int channels = 3;
  double margin_px = 6.0;       // centres may fall this far outside the image
  double log_scale_min = -0.3;  // metres
  double log_scale_max = 1.2;
  double logit_min = -1.5;
  double logit_max = 3.0;
  double z_min = 0.0;
  double z_max = 20.0;
};

// Surfels of 1-3 px (log scales 0..1) with moderate opacity (logits -1..1.5): the blending never reaches the
// early stop, so a loss through the renderer is smooth at the sampled parameters (the gradient checks' scenes).
inline SceneOptions SmoothSceneOptions(int count, int channels) {
  SceneOptions so;
  so.count = count;
  so.channels = channels;
  so.log_scale_min = 0.0;
  so.log_scale_max = 1.0;
  so.logit_min = -1.0;
  so.logit_max = 1.5;
  return so;
}

// Random surfels over the image of `cam` (and a margin around it), random orientations and unnormalised quats.
inline Surfels<double> RandomScene(const AffineCamera& cam, const SceneOptions& o, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  Surfels<double> s(o.count, o.channels);
  for (int i = 0; i < o.count; ++i) {
    const double col = -o.margin_px + uni(rng) * (cam.width + 2 * o.margin_px);
    const double row = -o.margin_px + uni(rng) * (cam.height + 2 * o.margin_px);
    const double z = o.z_min + uni(rng) * (o.z_max - o.z_min);
    s.means_in_tile.row(i) = PointAtPixel(cam, col, row, z).transpose();
    Eigen::Vector4d q(gauss(rng), gauss(rng), gauss(rng), gauss(rng));
    q *= 0.5 + uni(rng);  // unnormalised on purpose
    s.quats.row(i) = q.transpose();
    for (int k = 0; k < 2; ++k)
      s.log_scales(i, k) = o.log_scale_min + uni(rng) * (o.log_scale_max - o.log_scale_min);
    s.opacity_logits[i] = o.logit_min + uni(rng) * (o.logit_max - o.logit_min);
    for (int c = 0; c < o.channels; ++c) s.features(i, c) = uni(rng);
  }
  return s;
}

// Rotation whose plane contains the view direction d (the surfel is seen exactly edge-on).
inline Eigen::Vector4d EdgeOnQuat(const AffineCamera& cam, double spin) {
  const Eigen::Vector3d d = cam.ViewDirection();
  Eigen::Vector3d other = Eigen::Vector3d(std::cos(spin), std::sin(spin), 0.3).normalized();
  Eigen::Vector3d tv = (other - other.dot(d) * d).normalized();
  Eigen::Matrix3d R;
  R.col(0) = d;
  R.col(1) = tv;
  R.col(2) = d.cross(tv);
  return QuatFromRotation(R);
}

// An image shaped like `like` whose value k (in storage order) is step (k % period) + offset: a fixed, mixed-sign
// output gradient for backward comparisons.
template <typename T>
Image<T> PatternImage(const Image<T>& like, int period, T step, T offset) {
  Image<T> out(like.channels, like.height, like.width);
  for (std::size_t k = 0; k < out.data.size(); ++k) out.data[k] = T(k % std::size_t(period)) * step + offset;
  return out;
}

// Relative max error: max |a - b| / max |b| (or the absolute error when b is all zero).
template <typename A, typename B>
double RelMaxError(const A& a, const B& b) {
  double num = 0.0, den = 0.0;
  for (std::size_t k = 0; k < b.size(); ++k) {
    num = std::max(num, std::abs(static_cast<double>(a[k]) - static_cast<double>(b[k])));
    den = std::max(den, std::abs(static_cast<double>(b[k])));
  }
  return den > 0 ? num / den : num;
}

// A scene mixing every hard case: edge-on surfels, surfels partly outside the image, empty tiles (the right part
// of the image has no surfel) and a deep stack of overlapping surfels.
inline Surfels<double> HardScene(const AffineCamera& cam, std::uint64_t seed) {
  SceneOptions so;
  so.count = 150;
  so.channels = 4;
  Surfels<double> s = RandomScene(cam, so, seed);
  // Keep the right third empty: pull surfels there back to the left.
  for (int i = 0; i < s.size(); ++i) {
    const Eigen::Vector3d p = s.means_in_tile.row(i).transpose();
    const Eigen::Vector2d x = cam.W * p + cam.b;
    if (x.x() > 0.6 * cam.width) {
      s.means_in_tile.row(i) = PointAtPixel(cam, x.x() - 0.5 * cam.width, x.y(), p.z()).transpose();
    }
  }
  // Edge-on surfels.
  for (int i = 0; i < 10; ++i) s.quats.row(i) = EdgeOnQuat(cam, 0.7 * i).transpose();
  // Deep overlap: 30 large surfels stacked over one spot.
  for (int i = 10; i < 40; ++i) {
    s.means_in_tile.row(i) = PointAtPixel(cam, 12.0 + 0.1 * i, 14.0, 0.5 * i).transpose();
    s.log_scales(i, 0) = 1.6;
    s.log_scales(i, 1) = 1.4;
    s.opacity_logits[i] = -0.5;
  }
  // Partly outside: centres on and beyond the borders.
  for (int i = 40; i < 48; ++i) {
    const bool left = i % 2 == 0;
    const double col = left ? -2.0 : 2.5 * (i - 40);
    const double row = left ? 3.0 * (i - 40) : (i % 4 == 1 ? -1.5 : cam.height + 2.0);
    s.means_in_tile.row(i) = PointAtPixel(cam, col, row, 4.0).transpose();
    s.log_scales(i, 0) = s.log_scales(i, 1) = 1.5;
  }
  return s;
}

}  // namespace satsplat::splat::testing
