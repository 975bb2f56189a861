#include "splat/shading.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace satsplat::splat {

namespace {

template <typename T>
std::string Shape(const Image<T>& i) {
  return std::to_string(i.channels) + "x" + std::to_string(i.height) + "x" + std::to_string(i.width);
}

}  // namespace

SunMapCoeffs SunMapOf(const AffineCamera& main, const AffineCamera& sun, const char* what) {
  Eigen::Matrix3d B;
  B.topRows<2>() = main.W;
  B.row(2) = Eigen::RowVector3d(0, 0, 1);
  const double det = B.determinant();
  if (!(std::abs(det) > 1e-12 * main.W.squaredNorm())) {
    throw std::invalid_argument(std::string(what) +
                                ": the main camera cannot resolve ground x, y from a pixel and an altitude "
                                "(det [W; e_z] = " +
                                std::to_string(det) + ")");
  }
  const Eigen::Matrix<double, 2, 3> M = sun.W * B.inverse();
  SunMapCoeffs m;
  for (int r = 0; r < 2; ++r) {
    for (int c = 0; c < 2; ++c) m.K[2 * r + c] = M(r, c);
    m.k[r] = M(r, 2);
    m.b_main[r] = main.b[r];
    m.b_sun[r] = sun.b[r];
  }
  return m;
}

template <typename T>
void CheckShadeInputs(const ShadeInputs<T>& in, const char* what) {
  if (in.albedo == nullptr || in.altitude == nullptr || in.sun_altitude == nullptr) {
    throw std::invalid_argument(std::string(what) +
                                ": the shading needs the albedo, the altitude and the sun altitude");
  }
  const int h = in.altitude->height, w = in.altitude->width;
  if (in.altitude->channels != 1 || h <= 0 || w <= 0) {
    throw std::invalid_argument(std::string(what) + ": the altitude must be 1xHxW, got " + Shape(*in.altitude));
  }
  if (in.albedo->channels < 3 || in.albedo->height != h || in.albedo->width != w) {
    throw std::invalid_argument(std::string(what) + ": the albedo must be 3x" + std::to_string(h) + "x" +
                                std::to_string(w) + " or more channels, got " + Shape(*in.albedo));
  }
  if (in.sun_altitude->channels != 1 || in.sun_altitude->height <= 0 || in.sun_altitude->width <= 0) {
    throw std::invalid_argument(std::string(what) + ": the sun altitude must be 1xHsxWs, got " +
                                Shape(*in.sun_altitude));
  }
}

template <typename T>
void CheckShadeGradients(const ShadeInputs<T>& in, const ShadedView<T>& v, const Image<T>& grad_rendered,
                         const Image<T>& grad_visibility, const char* what) {
  const int h = in.altitude->height, w = in.altitude->width;
  if (v.sun_pixel == nullptr || v.sun_altitude_at_pixel == nullptr || v.visibility == nullptr ||
      v.sun_pixel->channels != 2 || v.sun_pixel->height != h || v.sun_pixel->width != w ||
      v.sun_altitude_at_pixel->data.size() != std::size_t(h) * w ||
      v.visibility->data.size() != std::size_t(h) * w) {
    throw std::invalid_argument(std::string(what) + ": the forward's q, D_sun and V must be 2, 1 and 1 x" +
                                std::to_string(h) + "x" + std::to_string(w));
  }
  if (grad_rendered.channels != 3 || grad_rendered.height != h || grad_rendered.width != w) {
    throw std::invalid_argument(std::string(what) + ": grad_rendered must be 3x" + std::to_string(h) + "x" +
                                std::to_string(w));
  }
  if (!grad_visibility.empty() &&
      (grad_visibility.channels != 1 || grad_visibility.height != h || grad_visibility.width != w)) {
    throw std::invalid_argument(std::string(what) + ": grad_visibility must be 1x" + std::to_string(h) + "x" +
                                std::to_string(w));
  }
}

template <typename T>
Shaded<T> ShadeCpu(const SunMapCoeffs& map, const ShadeConstants<T>& k, const ShadeInputs<T>& in) {
  CheckShadeInputs(in, "splat::ShadeCpu");
  const int h = in.altitude->height, w = in.altitude->width;
  const Image<T>& S = *in.sun_altitude;
  const Image<T>& albedo = *in.albedo;
  Shaded<T> out;
  out.sun_pixel = Image<T>(2, h, w);
  out.sun_altitude_at_pixel = Image<T>(1, h, w);
  out.visibility = Image<T>(1, h, w);
  out.rendered = Image<T>(3, h, w);
#pragma omp parallel for schedule(static) if (h * w >= 16384)
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      const T alb[3] = {albedo.at(0, row, col), albedo.at(1, row, col), albedo.at(2, row, col)};
      const ShadedPixel<T> p =
          ShadePixel(map, k, col, row, in.altitude->at(0, row, col), alb, S.data.data(), S.width, S.height);
      out.sun_pixel.at(0, row, col) = p.qx;
      out.sun_pixel.at(1, row, col) = p.qy;
      out.sun_altitude_at_pixel.at(0, row, col) = p.d;
      out.visibility.at(0, row, col) = p.vis;
      for (int c = 0; c < 3; ++c) out.rendered.at(c, row, col) = p.rendered[c];
    }
  }
  return out;
}

template <typename T>
ShadeGrads<T> ShadeBackwardCpu(const SunMapCoeffs& map, const ShadeConstants<T>& k, const ShadeInputs<T>& in,
                               const ShadedView<T>& v, const Image<T>& grad_rendered,
                               const Image<T>& grad_visibility, bool receiver_gradient, int albedo_channels) {
  CheckShadeInputs(in, "splat::ShadeBackwardCpu");
  CheckShadeGradients(in, v, grad_rendered, grad_visibility, "splat::ShadeBackwardCpu");
  const int h = in.altitude->height, w = in.altitude->width;
  const Image<T>& S = *in.sun_altitude;
  const Image<T>& albedo = *in.albedo;
  ShadeGrads<T> out;
  out.albedo = Image<T>(std::max(3, albedo_channels), h, w);
  out.altitude = Image<T>(1, h, w);
  out.sun_altitude = Image<T>(1, S.height, S.width);
  // Per block of kShadeRowBlock rows in parallel: the per-pixel gradients, the sums' partial sums, and dL/dD_sun
  // per pixel; then, in pixel order on one thread, the scatter of dL/dD_sun into S and the blocks' sums in block
  // order.
  const int blocks = (h + kShadeRowBlock - 1) / kShadeRowBlock;
  struct BlockSums {
    Eigen::Matrix3d gain = Eigen::Matrix3d::Zero();
    Eigen::Vector3d bias = Eigen::Vector3d::Zero(), ambient = Eigen::Vector3d::Zero();
    Eigen::Vector2d q = Eigen::Vector2d::Zero();
  };
  std::vector<BlockSums> sums(static_cast<std::size_t>(blocks));
  Image<T> g_sun_at_pixel(1, h, w);  // dL/dD_sun, 0 where the pixel is lit
#pragma omp parallel for schedule(static) if (h * w >= 16384)
  for (int blk = 0; blk < blocks; ++blk) {
    BlockSums& bs = sums[static_cast<std::size_t>(blk)];
    for (int row = blk * kShadeRowBlock; row < std::min(h, (blk + 1) * kShadeRowBlock); ++row) {
      for (int col = 0; col < w; ++col) {
        const T alb[3] = {albedo.at(0, row, col), albedo.at(1, row, col), albedo.at(2, row, col)};
        const T gr[3] = {grad_rendered.at(0, row, col), grad_rendered.at(1, row, col),
                         grad_rendered.at(2, row, col)};
        const ShadedPixelGrad<T> g = ShadePixelBackward(
            map, k, in.altitude->at(0, row, col), v.visibility->at(0, row, col),
            v.sun_altitude_at_pixel->at(0, row, col), v.sun_pixel->at(0, row, col), v.sun_pixel->at(1, row, col),
            alb, gr, grad_visibility.empty() ? T(0) : grad_visibility.at(0, row, col), S.data.data(), S.width,
            S.height, receiver_gradient);
        for (int c = 0; c < 3; ++c) {
          out.albedo.at(c, row, col) = g.albedo[c];
          bs.ambient[c] += g.ambient[c];
          bs.bias[c] += g.bias[c];
          for (int j = 0; j < 3; ++j) bs.gain(c, j) += g.gain[3 * c + j];
        }
        bs.q += Eigen::Vector2d(g.q[0], g.q[1]);
        g_sun_at_pixel.at(0, row, col) = g.d;
        out.altitude.at(0, row, col) = g.a;
      }
    }
  }
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      const T g_d = g_sun_at_pixel.at(0, row, col);
      if (g_d == T(0)) continue;
      const BilinearTap<T> t =
          BilinearTapAt(v.sun_pixel->at(0, row, col), v.sun_pixel->at(1, row, col), S.width, S.height);
      int index[4];
      T weight[4];
      BilinearWeights(t, S.width, index, weight);
      for (int j = 0; j < 4; ++j) out.sun_altitude.data[std::size_t(index[j])] += g_d * weight[j];
    }
  }
  for (const BlockSums& bs : sums) {
    out.gain += bs.gain;
    out.bias += bs.bias;
    out.ambient += bs.ambient;
    out.q += bs.q;
  }
  return out;
}

template void CheckShadeInputs<float>(const ShadeInputs<float>&, const char*);
template void CheckShadeInputs<double>(const ShadeInputs<double>&, const char*);
template void CheckShadeGradients<float>(const ShadeInputs<float>&, const ShadedView<float>&, const Image<float>&,
                                         const Image<float>&, const char*);
template void CheckShadeGradients<double>(const ShadeInputs<double>&, const ShadedView<double>&,
                                          const Image<double>&, const Image<double>&, const char*);
template Shaded<float> ShadeCpu<float>(const SunMapCoeffs&, const ShadeConstants<float>&,
                                       const ShadeInputs<float>&);
template Shaded<double> ShadeCpu<double>(const SunMapCoeffs&, const ShadeConstants<double>&,
                                         const ShadeInputs<double>&);
template ShadeGrads<float> ShadeBackwardCpu<float>(const SunMapCoeffs&, const ShadeConstants<float>&,
                                                   const ShadeInputs<float>&, const ShadedView<float>&,
                                                   const Image<float>&, const Image<float>&, bool, int);
template ShadeGrads<double> ShadeBackwardCpu<double>(const SunMapCoeffs&, const ShadeConstants<double>&,
                                                     const ShadeInputs<double>&, const ShadedView<double>&,
                                                     const Image<double>&, const Image<double>&, bool, int);

}  // namespace satsplat::splat
