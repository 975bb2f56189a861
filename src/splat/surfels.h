#pragma once
// Surfel parameters in structure-of-arrays form and planar images. The camera is splat/camera.h.

#include <Eigen/Core>
#include <cstddef>
#include <vector>

namespace satsplat::splat {

template <typename T>
using RowMatrix = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename T, int Cols>
using RowsOf = Eigen::Matrix<T, Eigen::Dynamic, Cols, Eigen::RowMajor>;

// N surfels, one array per attribute, row i of each array is surfel i. Also used for gradients (same shapes).
// - means_in_tile: centres p in the tile frame (x east, y north, z up; metres)
// - quats: rotation as a quaternion (w, x, y, z), not necessarily unit: the forward normalises it and the
//   gradient is taken with respect to the stored (unnormalised) value
// - log_scales: log s_u, log s_v (metres)
// - opacity_logits: o = sigmoid(logit)
// - features: any number of channels per surfel (albedo RGB first where the image formation uses it)
template <typename T>
struct Surfels {
  RowsOf<T, 3> means_in_tile;
  RowsOf<T, 4> quats;
  RowsOf<T, 2> log_scales;
  Eigen::Matrix<T, Eigen::Dynamic, 1> opacity_logits;
  RowMatrix<T> features;

  Surfels() = default;
  Surfels(int count, int channels) { Resize(count, channels); }

  int size() const { return static_cast<int>(means_in_tile.rows()); }
  int channels() const { return static_cast<int>(features.cols()); }
  void Resize(int count, int channels);
  void SetZero();
  // Throws std::invalid_argument when the arrays disagree in length or hold non-finite values.
  void Check() const;

  template <typename U>
  Surfels<U> Cast() const {
    Surfels<U> out;
    out.means_in_tile = means_in_tile.template cast<U>();
    out.quats = quats.template cast<U>();
    out.log_scales = log_scales.template cast<U>();
    out.opacity_logits = opacity_logits.template cast<U>();
    out.features = features.template cast<U>();
    return out;
  }
};

// Planar image, channel-major (C x H x W) like the paper's R in R^{C x H x W}; empty (channels == 0) means
// "not requested" for outputs and "zero" for output gradients.
template <typename T>
struct Image {
  int channels = 0;
  int height = 0;
  int width = 0;
  std::vector<T> data;

  Image() = default;
  Image(int c, int h, int w, T fill = T(0))
      : channels(c), height(h), width(w), data(static_cast<std::size_t>(c) * h * w, fill) {}
  bool empty() const { return channels == 0; }
  std::size_t plane() const { return static_cast<std::size_t>(height) * width; }
  T& at(int c, int row, int col) { return data[c * plane() + static_cast<std::size_t>(row) * width + col]; }
  const T& at(int c, int row, int col) const {
    return data[c * plane() + static_cast<std::size_t>(row) * width + col];
  }
};

}  // namespace satsplat::splat
