#include "splat/image_formation.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

namespace satsplat::splat {

namespace {

// q = K (x - b) + k A + b_sun: the sun pixel of the point p with W p + b = x and p.z = A.
struct SunMap {
  Eigen::Matrix2d K;
  Eigen::Vector2d k;
  Eigen::Vector2d b_main;
  Eigen::Vector2d b_sun;
};

SunMap MakeSunMap(const AffineCamera& main, const AffineCamera& sun) {
  Eigen::Matrix3d B;
  B.topRows<2>() = main.W;
  B.row(2) = Eigen::RowVector3d(0, 0, 1);
  const double det = B.determinant();
  if (!(std::abs(det) > 1e-12 * main.W.squaredNorm())) {
    throw std::invalid_argument(
        "splat::RenderSatelliteView: the main camera cannot resolve ground x, y from a "
        "pixel and an altitude (det [W; e_z] = " +
        std::to_string(det) + ")");
  }
  const Eigen::Matrix3d B_inv = B.inverse();
  const Eigen::Matrix<double, 2, 3> M = sun.W * B_inv;
  SunMap m;
  m.K = M.leftCols<2>();
  m.k = M.col(2);
  m.b_main = main.b;
  m.b_sun = sun.b;
  return m;
}

// Edge-clamped bilinear sample and its gradient with respect to the sample position.
template <typename T>
struct Bilinear {
  int x0, x1, y0, y1;
  T fx, fy;
};

template <typename T>
Bilinear<T> BilinearAt(T qx, T qy, int width, int height) {
  const T fx0 = std::floor(qx), fy0 = std::floor(qy);
  Bilinear<T> s;
  s.fx = qx - fx0;
  s.fy = qy - fy0;
  // Clamp in floating point before converting so that far-away samples do not overflow int.
  const T cx = std::clamp(fx0, T(-1), static_cast<T>(width)), cy = std::clamp(fy0, T(-1), static_cast<T>(height));
  const int ix = static_cast<int>(cx), iy = static_cast<int>(cy);
  s.x0 = std::clamp(ix, 0, width - 1);
  s.x1 = std::clamp(ix + 1, 0, width - 1);
  s.y0 = std::clamp(iy, 0, height - 1);
  s.y1 = std::clamp(iy + 1, 0, height - 1);
  return s;
}

// depth <- depth / (alpha + kAltitudeAlphaEps), per pixel.
template <typename T>
void NormaliseByAlpha(Image<T>* depth, const Image<T>& alpha) {
  for (std::size_t k = 0; k < depth->data.size(); ++k)
    depth->data[k] /= alpha.data[k] + static_cast<T>(kAltitudeAlphaEps);
}

// Backward of NormaliseByAlpha for the normalised map a_n = a / (alpha + eps): the gradient g on a_n becomes
// g / (alpha + eps) on the raw blend and -g a_n / (alpha + eps) on alpha (both written, not accumulated).
template <typename T>
void NormaliseByAlphaBackward(const Image<T>& normalised, const Image<T>& alpha, Image<T>* grad_depth,
                              Image<T>* grad_alpha) {
  *grad_alpha = Image<T>(1, alpha.height, alpha.width);
  for (std::size_t k = 0; k < grad_depth->data.size(); ++k) {
    const T inv = T(1) / (alpha.data[k] + static_cast<T>(kAltitudeAlphaEps));
    const T g = grad_depth->data[k];
    grad_depth->data[k] = g * inv;
    grad_alpha->data[k] = -g * normalised.data[k] * inv;
  }
}

// img += add (img allocated like `add` where empty); nothing for an empty `add`.
template <typename T>
void AddImage(Image<T>* img, const Image<T>& add) {
  if (add.empty()) return;
  if (img->empty()) {
    *img = add;
    return;
  }
  if (img->data.size() != add.data.size()) {
    throw std::invalid_argument("splat::RenderSatelliteViewBackward: a main output gradient of the wrong size");
  }
  for (std::size_t k = 0; k < add.data.size(); ++k) img->data[k] += add.data[k];
}

// The main render's options (forward and backward): albedo, altitude, alpha, and the geometry outputs on request.
RenderOptions MainRenderOptions(const ImageFormationOptions& options) {
  RenderOptions mo;
  mo.features = mo.depth = mo.alpha = true;
  mo.median = options.median_receiver;
  mo.normal = mo.distortion = options.geometry_outputs;
  mo.depth_measure = DepthMeasure::kAltitude;
  mo.deterministic = options.deterministic;
  mo.backend = options.backend;
  return mo;
}

// The sun render's options (forward and backward): altitude and alpha.
RenderOptions SunRenderOptions(const ImageFormationOptions& options) {
  RenderOptions so;
  so.features = false;
  so.depth = so.alpha = true;
  so.depth_measure = DepthMeasure::kAltitude;
  so.deterministic = options.deterministic;
  so.backend = options.backend;
  return so;
}

// Rows per block of the backward's per-pixel loop (the blocks' sums are added in block order).
constexpr int kBackwardRowBlock = 8;

template <typename T>
void CheckRadiometry(const Radiometry& r) {
  if (!r.gain.allFinite() || !r.bias.allFinite() || !r.ambient.allFinite()) {
    throw std::invalid_argument("splat::RenderSatelliteView: non-finite radiometry");
  }
}

}  // namespace

template <typename T>
SatelliteView<T> RenderSatelliteView(const Surfels<T>& surfels, const AffineCamera& main, const AffineCamera& sun,
                                     const Radiometry& radiometry, const ImageFormationOptions& options) {
  if (surfels.channels() < kAlbedoChannels) {
    throw std::invalid_argument(
        "splat::RenderSatelliteView: surfels need at least 3 feature channels (albedo), got " +
        std::to_string(surfels.channels()));
  }
  CheckRadiometry<T>(radiometry);
  const SunMap map = MakeSunMap(main, sun);
  SatelliteView<T> v;
  RenderOutputs<T> m = Render(surfels, main, MainRenderOptions(options), &v.main_state);
  if (options.geometry_outputs) {
    v.main_geometry.depth = m.depth;  // before the normalisation below
    v.main_geometry.alpha = m.alpha;
    v.main_geometry.normal = std::move(m.normal);
    v.main_geometry.distortion = std::move(m.distortion);
  }
  const RenderOptions so = SunRenderOptions(options);
  RenderOutputs<T> s = Render(surfels, sun, so, &v.sun_state);
  if (options.normalise_altitude) {
    if (!options.median_receiver) NormaliseByAlpha(&m.depth, m.alpha);
    NormaliseByAlpha(&s.depth, s.alpha);
  }
  if (options.median_receiver) m.depth = std::move(m.median);

  const int h = main.height, w = main.width, channels = surfels.channels();
  v.albedo = Image<T>(kAlbedoChannels, h, w);
  for (int c = 0; c < kAlbedoChannels; ++c)
    std::copy_n(m.features.data.begin() + static_cast<std::ptrdiff_t>(c * m.features.plane()), m.features.plane(),
                v.albedo.data.begin() + static_cast<std::ptrdiff_t>(c * v.albedo.plane()));
  (void)channels;
  v.altitude = std::move(m.depth);
  v.alpha = std::move(m.alpha);
  v.sun_altitude = std::move(s.depth);
  v.sun_alpha = std::move(s.alpha);
  v.sun_pixel = Image<T>(2, h, w);
  v.sun_altitude_at_pixel = Image<T>(1, h, w);
  v.visibility = Image<T>(1, h, w);
  v.rendered = Image<T>(kAlbedoChannels, h, w);
  const T rho = static_cast<T>(options.shadow_density);
  const T eps = static_cast<T>(options.shadow_bias_m);
  const Eigen::Matrix<T, 3, 3> C = radiometry.gain.cast<T>();
  const Eigen::Matrix<T, 3, 1> bias = radiometry.bias.cast<T>();
  const Eigen::Matrix<T, 3, 1> la = radiometry.ambient.cast<T>();
  const Image<T>& S = v.sun_altitude;
#pragma omp parallel for schedule(static) if (h * w >= 16384)
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      const T a = v.altitude.at(0, row, col);
      const Eigen::Vector2d x(col, row);
      const Eigen::Vector2d q = map.K * (x - map.b_main) + map.k * static_cast<double>(a) + map.b_sun;
      const T qx = static_cast<T>(q.x()), qy = static_cast<T>(q.y());
      v.sun_pixel.at(0, row, col) = qx;
      v.sun_pixel.at(1, row, col) = qy;
      const Bilinear<T> bl = BilinearAt(qx, qy, S.width, S.height);
      const T d = (T(1) - bl.fy) * ((T(1) - bl.fx) * S.at(0, bl.y0, bl.x0) + bl.fx * S.at(0, bl.y0, bl.x1)) +
                  bl.fy * ((T(1) - bl.fx) * S.at(0, bl.y1, bl.x0) + bl.fx * S.at(0, bl.y1, bl.x1));
      v.sun_altitude_at_pixel.at(0, row, col) = d;
      const T vis = std::exp(-rho * std::max(T(0), d - a - eps));
      v.visibility.at(0, row, col) = vis;
      Eigen::Matrix<T, 3, 1> alb(v.albedo.at(0, row, col), v.albedo.at(1, row, col), v.albedo.at(2, row, col));
      const Eigen::Matrix<T, 3, 1> corrected = C * alb + bias;
      for (int c = 0; c < 3; ++c) v.rendered.at(c, row, col) = corrected[c] * (vis + (T(1) - vis) * la[c]);
    }
  }
  return v;
}

template <typename T>
void RenderSatelliteViewBackward(const Surfels<T>& surfels, const AffineCamera& main, const AffineCamera& sun,
                                 const Radiometry& radiometry, const ImageFormationOptions& options,
                                 const SatelliteView<T>& v, const Image<T>& grad_rendered,
                                 const Image<T>& grad_visibility, SatelliteViewGrads<T>* grads,
                                 DensifyStats* stats, const OutputGrads<T>* main_output_grads) {
  grads->surfels.Resize(surfels.size(), surfels.channels());
  grads->surfels.SetZero();
  RenderSatelliteViewBackwardAdd(surfels, main, sun, radiometry, options, v, grad_rendered, grad_visibility, grads,
                                 stats, main_output_grads);
}

template <typename T>
void RenderSatelliteViewBackwardAdd(const Surfels<T>& surfels, const AffineCamera& main, const AffineCamera& sun,
                                    const Radiometry& radiometry, const ImageFormationOptions& options,
                                    const SatelliteView<T>& v, const Image<T>& grad_rendered,
                                    const Image<T>& grad_visibility, SatelliteViewGrads<T>* grads,
                                    DensifyStats* stats, const OutputGrads<T>* main_output_grads) {
  const int h = main.height, w = main.width, channels = surfels.channels();
  if (grad_rendered.channels != 3 || grad_rendered.height != h || grad_rendered.width != w) {
    throw std::invalid_argument("splat::RenderSatelliteViewBackward: grad_rendered must be 3x" +
                                std::to_string(h) + "x" + std::to_string(w));
  }
  if (!grad_visibility.empty() &&
      (grad_visibility.channels != 1 || grad_visibility.height != h || grad_visibility.width != w)) {
    throw std::invalid_argument("splat::RenderSatelliteViewBackward: grad_visibility must be 1x" +
                                std::to_string(h) + "x" + std::to_string(w));
  }
  const SunMap map = MakeSunMap(main, sun);
  const T rho = static_cast<T>(options.shadow_density);
  const T eps = static_cast<T>(options.shadow_bias_m);
  const Eigen::Matrix<T, 3, 3> C = radiometry.gain.cast<T>();
  const Eigen::Matrix<T, 3, 1> bias = radiometry.bias.cast<T>();
  const Eigen::Matrix<T, 3, 1> la = radiometry.ambient.cast<T>();
  const Image<T>& S = v.sun_altitude;

  OutputGrads<T> main_g;
  main_g.features = Image<T>(channels, h, w);
  main_g.depth = Image<T>(1, h, w);
  OutputGrads<T> sun_g;
  sun_g.depth = Image<T>(1, S.height, S.width);
  // Per block of kBackwardRowBlock rows in parallel: the per-pixel gradients, the radiometry's and q's partial
  // sums, and dL/dD_sun per pixel; then, in pixel order on one thread, the scatter of dL/dD_sun into the sun image
  // and the blocks' sums in block order (deterministic on any thread count).
  const int blocks = (h + kBackwardRowBlock - 1) / kBackwardRowBlock;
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
    for (int row = blk * kBackwardRowBlock; row < std::min(h, (blk + 1) * kBackwardRowBlock); ++row) {
      for (int col = 0; col < w; ++col) {
        const T a = v.altitude.at(0, row, col);
        const T vis = v.visibility.at(0, row, col);
        const T d = v.sun_altitude_at_pixel.at(0, row, col);
        Eigen::Matrix<T, 3, 1> alb(v.albedo.at(0, row, col), v.albedo.at(1, row, col), v.albedo.at(2, row, col));
        const Eigen::Matrix<T, 3, 1> corrected = C * alb + bias;
        Eigen::Matrix<T, 3, 1> g_corr;
        T g_vis = grad_visibility.empty() ? T(0) : grad_visibility.at(0, row, col);
        for (int c = 0; c < 3; ++c) {
          const T gr = grad_rendered.at(c, row, col);
          const T shade = vis + (T(1) - vis) * la[c];
          g_corr[c] = gr * shade;
          const T g_shade = gr * corrected[c];
          bs.ambient[c] += static_cast<double>(g_shade * (T(1) - vis));
          g_vis += g_shade * (T(1) - la[c]);
        }
        bs.bias += g_corr.template cast<double>();
        bs.gain += (g_corr * alb.transpose()).template cast<double>();
        const Eigen::Matrix<T, 3, 1> g_alb = C.transpose() * g_corr;
        for (int c = 0; c < 3; ++c) main_g.features.at(c, row, col) = g_alb[c];
        T g_a = T(0);
        if (d - a - eps > T(0)) {
          // V = exp(-rho (D - A - eps))
          const T g_excess = -rho * vis * g_vis;
          g_a -= g_excess;
          const T g_d = g_excess;
          g_sun_at_pixel.at(0, row, col) = g_d;
          const T qx = v.sun_pixel.at(0, row, col), qy = v.sun_pixel.at(1, row, col);
          const Bilinear<T> bl = BilinearAt(qx, qy, S.width, S.height);
          const T s00 = S.at(0, bl.y0, bl.x0), s01 = S.at(0, bl.y0, bl.x1);
          const T s10 = S.at(0, bl.y1, bl.x0), s11 = S.at(0, bl.y1, bl.x1);
          const T dd_dqx = (T(1) - bl.fy) * (s01 - s00) + bl.fy * (s11 - s10);
          const T dd_dqy = (T(1) - bl.fx) * (s10 - s00) + bl.fx * (s11 - s01);
          const Eigen::Vector2d g_q(static_cast<double>(g_d * dd_dqx), static_cast<double>(g_d * dd_dqy));
          // q = K (x - b) + k A + b_sun
          g_a += static_cast<T>(map.k.dot(g_q));
          bs.q += g_q;
        }
        main_g.depth.at(0, row, col) = options.receiver_gradient ? g_a : T(0);
      }
    }
  }
  for (int row = 0; row < h; ++row) {
    for (int col = 0; col < w; ++col) {
      const T g_d = g_sun_at_pixel.at(0, row, col);
      if (g_d == T(0)) continue;
      const Bilinear<T> bl =
          BilinearAt(v.sun_pixel.at(0, row, col), v.sun_pixel.at(1, row, col), S.width, S.height);
      sun_g.depth.at(0, bl.y0, bl.x0) += g_d * (T(1) - bl.fy) * (T(1) - bl.fx);
      sun_g.depth.at(0, bl.y0, bl.x1) += g_d * (T(1) - bl.fy) * bl.fx;
      sun_g.depth.at(0, bl.y1, bl.x0) += g_d * bl.fy * (T(1) - bl.fx);
      sun_g.depth.at(0, bl.y1, bl.x1) += g_d * bl.fy * bl.fx;
    }
  }
  Eigen::Matrix3d g_gain = Eigen::Matrix3d::Zero();
  Eigen::Vector3d g_bias = Eigen::Vector3d::Zero(), g_ambient = Eigen::Vector3d::Zero();
  Eigen::Vector2d g_q_sum = Eigen::Vector2d::Zero();
  for (const BlockSums& bs : sums) {
    g_gain += bs.gain;
    g_bias += bs.bias;
    g_ambient += bs.ambient;
    g_q_sum += bs.q;
  }
  if (options.median_receiver) {
    main_g.median = std::move(main_g.depth);
    main_g.depth = Image<T>();
  } else if (options.normalise_altitude) {
    NormaliseByAlphaBackward(v.altitude, v.alpha, &main_g.depth, &main_g.alpha);
  }
  if (options.normalise_altitude)
    NormaliseByAlphaBackward(v.sun_altitude, v.sun_alpha, &sun_g.depth, &sun_g.alpha);
  if (main_output_grads != nullptr) {
    if (!options.geometry_outputs) {
      throw std::invalid_argument(
          "splat::RenderSatelliteViewBackward: main_output_grads needs ImageFormationOptions::geometry_outputs");
    }
    AddImage(&main_g.depth, main_output_grads->depth);
    AddImage(&main_g.alpha, main_output_grads->alpha);
    AddImage(&main_g.normal, main_output_grads->normal);
    AddImage(&main_g.distortion, main_output_grads->distortion);
  }
  SatelliteViewGrads<T>& g = *grads;
  Eigen::Vector2d b_main = Eigen::Vector2d::Zero(), b_sun = Eigen::Vector2d::Zero();
  RenderBackwardAdd(surfels, main, MainRenderOptions(options), v.main_state, main_g, &g.surfels, &b_main, stats);
  const RenderOptions so = SunRenderOptions(options);
  if (!options.caster_gradient) {
    sun_g.depth = Image<T>();
    sun_g.alpha = Image<T>();
  }
  RenderBackwardAdd(surfels, sun, so, v.sun_state, sun_g, &g.surfels, &b_sun, nullptr);

  g.gain = g_gain;
  g.bias = g_bias;
  g.ambient = g_ambient;
  g.b_main = b_main - map.K.transpose() * g_q_sum;
  g.b_sun = b_sun + g_q_sum;
}

template SatelliteView<float> RenderSatelliteView<float>(const Surfels<float>&, const AffineCamera&,
                                                         const AffineCamera&, const Radiometry&,
                                                         const ImageFormationOptions&);
template SatelliteView<double> RenderSatelliteView<double>(const Surfels<double>&, const AffineCamera&,
                                                           const AffineCamera&, const Radiometry&,
                                                           const ImageFormationOptions&);
template void RenderSatelliteViewBackward<float>(const Surfels<float>&, const AffineCamera&, const AffineCamera&,
                                                 const Radiometry&, const ImageFormationOptions&,
                                                 const SatelliteView<float>&, const Image<float>&,
                                                 const Image<float>&, SatelliteViewGrads<float>*, DensifyStats*,
                                                 const OutputGrads<float>*);
template void RenderSatelliteViewBackward<double>(const Surfels<double>&, const AffineCamera&, const AffineCamera&,
                                                  const Radiometry&, const ImageFormationOptions&,
                                                  const SatelliteView<double>&, const Image<double>&,
                                                  const Image<double>&, SatelliteViewGrads<double>*, DensifyStats*,
                                                  const OutputGrads<double>*);
template void RenderSatelliteViewBackwardAdd<float>(const Surfels<float>&, const AffineCamera&,
                                                    const AffineCamera&, const Radiometry&,
                                                    const ImageFormationOptions&, const SatelliteView<float>&,
                                                    const Image<float>&, const Image<float>&,
                                                    SatelliteViewGrads<float>*, DensifyStats*,
                                                    const OutputGrads<float>*);
template void RenderSatelliteViewBackwardAdd<double>(const Surfels<double>&, const AffineCamera&,
                                                     const AffineCamera&, const Radiometry&,
                                                     const ImageFormationOptions&, const SatelliteView<double>&,
                                                     const Image<double>&, const Image<double>&,
                                                     SatelliteViewGrads<double>*, DensifyStats*,
                                                     const OutputGrads<double>*);

}  // namespace satsplat::splat
