#include "splat/image_formation.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "splat/image_formation_kernels.h"
#include "splat/shading.h"

namespace satsplat::splat {

namespace {

// The coefficients of q(x) (shading.h's SunMapOf) and K as a matrix for the gradient on b.
struct SunMap {
  SunMapCoeffs coeffs;
  Eigen::Matrix2d K;
};

SunMap MakeSunMap(const AffineCamera& main, const AffineCamera& sun) {
  SunMap m;
  m.coeffs = SunMapOf(main, sun, "splat::RenderSatelliteView");
  m.K << m.coeffs.K[0], m.coeffs.K[1], m.coeffs.K[2], m.coeffs.K[3];
  return m;
}

// The sun camera cropped to the pixels the shading reads, for the main view's altitudes (SunCropOf).
template <typename T>
AffineCamera SunViewReached(const SunMapCoeffs& m, const AffineCamera& sun, const Image<T>& altitude) {
  double a_lo = 0, a_hi = 0;
  bool any = false;
  for (const T a : altitude.data) {
    const double d = static_cast<double>(a);
    if (!std::isfinite(d)) continue;
    a_lo = any ? std::min(a_lo, d) : d;
    a_hi = any ? std::max(a_hi, d) : d;
    any = true;
  }
  return image_formation_detail::SunCropOf(m, sun, altitude.width, altitude.height, a_lo, a_hi);
}

}  // namespace

namespace image_formation_detail {

// q(x) is affine in the pixel x and its altitude A, so over the main image and A's range it spans the box of the
// eight corners; the crop takes that box with the bilinear taps and one pixel more each side (q is rounded to
// float), within the sun image. A pixel of the crop renders what the same pixel of the whole sun image renders
// (the rasterizer's pixels do not depend on the image extent), and a q outside the sun image clamps to the same
// edge texels, so the shading is unchanged.
AffineCamera SunCropOf(const SunMapCoeffs& m, const AffineCamera& sun, int width, int height, double a_lo,
                       double a_hi) {
  double lo[2] = {0, 0}, hi[2] = {0, 0};
  bool first = true;
  for (const int col : {0, width - 1}) {
    for (const int row : {0, height - 1}) {
      for (const double a : {a_lo, a_hi}) {
        double q[2];
        SunPixelOf(m, col, row, a, q);
        for (int k = 0; k < 2; ++k) {
          lo[k] = first ? q[k] : std::min(lo[k], q[k]);
          hi[k] = first ? q[k] : std::max(hi[k], q[k]);
        }
        first = false;
      }
    }
  }
  const auto clamp_to = [](double v, int size) {
    return static_cast<int>(std::clamp(v, 0.0, static_cast<double>(size - 1)));
  };
  const int c0 = clamp_to(std::floor(lo[0]) - 1, sun.width), c1 = clamp_to(std::floor(hi[0]) + 2, sun.width);
  const int r0 = clamp_to(std::floor(lo[1]) - 1, sun.height), r1 = clamp_to(std::floor(hi[1]) + 2, sun.height);
  AffineCamera crop = sun;
  crop.b -= Eigen::Vector2d(c0, r0);
  crop.width = c1 - c0 + 1;
  crop.height = r1 - r0 + 1;
  return crop;
}

template <typename T>
ShadeConstants<T> MakeShadeConstants(const Radiometry& r, const ImageFormationOptions& options) {
  ShadeConstants<T> k;
  k.rho = static_cast<T>(options.shadow_density);
  k.eps = static_cast<T>(options.shadow_bias_m);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) k.gain[3 * i + j] = static_cast<T>(r.gain(i, j));
    k.bias[i] = static_cast<T>(r.bias[i]);
    k.ambient[i] = static_cast<T>(r.ambient[i]);
  }
  return k;
}

template ShadeConstants<float> MakeShadeConstants<float>(const Radiometry&, const ImageFormationOptions&);
template ShadeConstants<double> MakeShadeConstants<double>(const Radiometry&, const ImageFormationOptions&);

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

void CheckViewInputs(int channels, const Radiometry& r) {
  if (channels < kAlbedoChannels) {
    throw std::invalid_argument(
        "splat::RenderSatelliteView: surfels need at least 3 feature channels (albedo), got " +
        std::to_string(channels));
  }
  if (!r.gain.allFinite() || !r.bias.allFinite() || !r.ambient.allFinite()) {
    throw std::invalid_argument("splat::RenderSatelliteView: non-finite radiometry");
  }
}

}  // namespace image_formation_detail

namespace {

using image_formation_detail::MainRenderOptions;
using image_formation_detail::MakeShadeConstants;
using image_formation_detail::SunRenderOptions;

// depth <- depth / (alpha + kAltitudeAlphaEps), per pixel.
template <typename T>
void NormaliseByAlpha(Image<T>* depth, const Image<T>& alpha) {
  const image_formation_detail::NormaliseByAlphaFn<T> f{depth->data.data(), alpha.data.data(), depth->data.data(),
                                                        static_cast<T>(kAltitudeAlphaEps)};
  for (std::size_t k = 0; k < depth->data.size(); ++k) f(static_cast<long long>(k));
}

// Backward of NormaliseByAlpha for the normalised map a_n = a / (alpha + eps): the gradient g on a_n becomes
// g / (alpha + eps) on the raw blend and -g a_n / (alpha + eps) on alpha (both written, not accumulated).
template <typename T>
void NormaliseByAlphaBackward(const Image<T>& normalised, const Image<T>& alpha, Image<T>* grad_depth,
                              Image<T>* grad_alpha) {
  *grad_alpha = Image<T>(1, alpha.height, alpha.width);
  const image_formation_detail::NormaliseByAlphaBackwardFn<T> f{
      normalised.data.data(),  alpha.data.data(),       grad_depth->data.data(),
      grad_depth->data.data(), grad_alpha->data.data(), static_cast<T>(kAltitudeAlphaEps)};
  for (std::size_t k = 0; k < grad_depth->data.size(); ++k) f(static_cast<long long>(k));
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

}  // namespace

template <typename T>
SatelliteView<T> RenderSatelliteView(const Surfels<T>& surfels, const AffineCamera& main, const AffineCamera& sun,
                                     const Radiometry& radiometry, const ImageFormationOptions& options) {
  image_formation_detail::CheckViewInputs(surfels.channels(), radiometry);
  const SunMap map = MakeSunMap(main, sun);
  SatelliteView<T> v;
  RenderOutputs<T> m = Render(surfels, main, MainRenderOptions(options), &v.main_state);
  if (options.geometry_outputs) {
    v.main_geometry.depth = m.depth;  // before the normalisation below
    v.main_geometry.alpha = m.alpha;
    v.main_geometry.normal = std::move(m.normal);
    v.main_geometry.distortion = std::move(m.distortion);
  }
  if (options.normalise_altitude && !options.median_receiver) NormaliseByAlpha(&m.depth, m.alpha);
  if (options.median_receiver) m.depth = std::move(m.median);
  v.sun_rendered = options.crop_sun_view ? SunViewReached(map.coeffs, sun, m.depth) : sun;
  const RenderOptions so = SunRenderOptions(options);
  RenderOutputs<T> s = Render(surfels, v.sun_rendered, so, &v.sun_state);
  if (options.normalise_altitude) NormaliseByAlpha(&s.depth, s.alpha);

  const int h = main.height, w = main.width;
  v.albedo = Image<T>(kAlbedoChannels, h, w);
  for (int c = 0; c < kAlbedoChannels; ++c)
    std::copy_n(m.features.data.begin() + static_cast<std::ptrdiff_t>(c * m.features.plane()), m.features.plane(),
                v.albedo.data.begin() + static_cast<std::ptrdiff_t>(c * v.albedo.plane()));
  v.altitude = std::move(m.depth);
  v.alpha = std::move(m.alpha);
  v.sun_altitude = std::move(s.depth);
  v.sun_alpha = std::move(s.alpha);
  const ShadeInputs<T> in{&v.albedo, &v.altitude, &v.sun_altitude};
  Shaded<T> shaded =
      ShadeCpu(MakeSunMap(main, v.sun_rendered).coeffs, MakeShadeConstants<T>(radiometry, options), in);
  v.sun_pixel = std::move(shaded.sun_pixel);
  v.sun_altitude_at_pixel = std::move(shaded.sun_altitude_at_pixel);
  v.visibility = std::move(shaded.visibility);
  v.rendered = std::move(shaded.rendered);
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
  (void)sun;  // the sun view as rendered: v.sun_rendered
  const SunMap map = MakeSunMap(main, v.sun_rendered);
  const ShadeInputs<T> in{&v.albedo, &v.altitude, &v.sun_altitude};
  const ShadedView<T> shaded{&v.sun_pixel, &v.sun_altitude_at_pixel, &v.visibility};
  ShadeGrads<T> sg =
      ShadeBackwardCpu(map.coeffs, MakeShadeConstants<T>(radiometry, options), in, shaded, grad_rendered,
                       grad_visibility, options.receiver_gradient, surfels.channels());
  OutputGrads<T> main_g;
  main_g.features = std::move(sg.albedo);
  main_g.depth = std::move(sg.altitude);
  OutputGrads<T> sun_g;
  sun_g.depth = std::move(sg.sun_altitude);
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
  RenderBackwardAdd(surfels, v.sun_rendered, so, v.sun_state, sun_g, &g.surfels, &b_sun, nullptr);

  g.gain = sg.gain;
  g.bias = sg.bias;
  g.ambient = sg.ambient;
  g.b_main = b_main - map.K.transpose() * sg.q;
  g.b_sun = b_sun + sg.q;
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
