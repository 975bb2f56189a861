#pragma once
// The satellite image formation (image_formation.h) over an *executor*, on buffers in the executor's memory: the
// sequence RenderSatelliteView and RenderSatelliteViewBackwardAdd run (the main render, A, the sun crop, the
// sun render, S, the shading; then the shading's backward, the normalisations' backward, the geometry terms'
// gradients, both renders' backward) with its per-pixel glue as functors of one element, so that the same code
// runs on a CUDA device (image_formation_cuda.h: the device-resident step's image formation, nothing but scalars
// crossing to the host) and on the host (its tests, against the CPU image formation to the bit).
//
// An executor E provides:
//   template <class F> void Launch(long long n, const F& f);       f(i) for i in [0, n), any order, for the
//                                                                  functors of image_formation_math.h
//   template <typename T> using Buffer = ...;                      T* Get(std::size_t n) (grows, keeps nothing
//                                                                  when it grows), T* data() const
//   bool FiniteRange(const float* v, long long n, double* lo, double* hi);   the finite values' range; false
//                                                                  when there is none
//   using RasterState = ...;                                       what a render keeps for its backward
//   void Render(const SurfelArrays&, const AffineCamera&, const RenderOptions&, const ImagePointers<float>& out,
//               RasterState*);                                     the requested planes written
//   Eigen::Vector2d RenderBackwardAdd(const SurfelArrays&, const AffineCamera&, const RenderOptions&,
//               const RasterState&, const ImagePointers<const float>& output_grads, const GradArrays& add_into,
//               const DensifyStatArrays* stats);                   surfel gradients added into add_into's five
//                                                                  arrays, stats accumulated (null: none); dL/db
//   void Shade(...), void ShadeBackward(...)                       shading_cuda_kernels.h's ShadeOnDevice and
//                                                                  ShadeBackwardOnDevice on E's memory
// The host test executor is tests/splat/host_raster_executor.h; the device's is raster_executor_cuda.h
// (CudaSatelliteView, image_formation_cuda.h, runs this sequence on it).

#include <Eigen/Core>
#include <cstddef>
#include <stdexcept>
#include <string>

#include "splat/camera.h"
#include "splat/image_formation.h"
#include "splat/image_formation_math.h"
#include "splat/raster_arrays.h"
#include "splat/shading.h"
#include "splat/shading_math.h"

namespace satsplat::splat {

namespace image_formation_detail {

// The pieces RenderSatelliteView and the executor's sequence share (image_formation.cc).
// The sun camera cropped to the pixels the shading of a width x height main view with altitudes in
// [a_lo, a_hi] reads (ImageFormationOptions::crop_sun_view; a_lo = a_hi = 0 when no altitude is finite).
AffineCamera SunCropOf(const SunMapCoeffs& map, const AffineCamera& sun, int width, int height, double a_lo,
                       double a_hi);
template <typename T>
ShadeConstants<T> MakeShadeConstants(const Radiometry& r, const ImageFormationOptions& options);
// The main render's options (albedo, altitude, alpha; median, normal and distortion on request) and the sun
// render's (altitude and alpha).
RenderOptions MainRenderOptions(const ImageFormationOptions& options);
RenderOptions SunRenderOptions(const ImageFormationOptions& options);
// std::invalid_argument unless the radiometry is finite and the surfels have the albedo's channels.
void CheckViewInputs(int channels, const Radiometry& r);

}  // namespace image_formation_detail

// One view's image formation in an executor's memory: what the forward rendered and what its backward reads,
// kept (and grown, never shrunk) across views.
template <class E>
struct SatelliteViewOn {
  using Buffer = typename E::template Buffer<float>;
  AffineCamera main;          // the main camera of the last forward
  AffineCamera sun_rendered;  // the sun camera its sun view was rendered on (SatelliteView::sun_rendered)
  int channels = 0;           // the surfels' feature channels
  // The main render: features (channels 0..2 the albedo), the raw altitude blend, alpha, the median's altitude
  // (median_receiver) and the geometry outputs (geometry_outputs: SatelliteView::main_geometry).
  Buffer features, depth, alpha, median, normal, distortion;
  Buffer altitude;                 // A (blend / alpha, the raw blend or the median)
  Buffer sun_altitude, sun_alpha;  // S (normalised like A) and its alpha, on sun_rendered's grid
  Buffer sun_pixel, sun_altitude_at_pixel, visibility, rendered;  // q (2 planes), D_sun, V, R (3 planes)
  typename E::RasterState main_state, sun_state;
  // The backward's scratch.
  Buffer grad_features, grad_altitude, grad_alpha, grad_sun_altitude, grad_sun_alpha;
};

// SatelliteViewGrads' sums (the surfels' gradients are added into the caller's arrays).
struct SatelliteViewSums {
  Eigen::Matrix3d gain = Eigen::Matrix3d::Zero();
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d ambient = Eigen::Vector3d::Zero();
  Eigen::Vector2d b_main = Eigen::Vector2d::Zero();
  Eigen::Vector2d b_sun = Eigen::Vector2d::Zero();
};

// RenderSatelliteView for the surfels `s` in E's memory, into *v.
template <class E>
void RenderSatelliteViewOn(E& ex, const SurfelArrays& s, const AffineCamera& main, const AffineCamera& sun,
                           const Radiometry& radiometry, const ImageFormationOptions& options,
                           SatelliteViewOn<E>* v) {
  namespace d = image_formation_detail;
  d::CheckViewInputs(s.channels, radiometry);
  const SunMapCoeffs full_map = SunMapOf(main, sun, "splat::RenderSatelliteView");
  const long long n = static_cast<long long>(main.width) * main.height;
  const std::size_t un = static_cast<std::size_t>(n);
  const float eps = static_cast<float>(kAltitudeAlphaEps);
  v->main = main;
  v->channels = s.channels;
  const RenderOptions mo = d::MainRenderOptions(options);
  ImagePointers<float> out;
  out.features = v->features.Get(un * static_cast<std::size_t>(s.channels));
  out.depth = v->depth.Get(un);
  out.alpha = v->alpha.Get(un);
  if (mo.median) out.median = v->median.Get(un);
  if (mo.normal) out.normal = v->normal.Get(3 * un);
  if (mo.distortion) out.distortion = v->distortion.Get(un);
  ex.Render(s, main, mo, out, &v->main_state);

  float* A = v->altitude.Get(un);
  if (options.median_receiver) {
    ex.Launch(n, d::CopyFn{out.median, A});
  } else if (options.normalise_altitude) {
    ex.Launch(n, d::NormaliseByAlphaFn<float>{out.depth, out.alpha, A, eps});
  } else {
    ex.Launch(n, d::CopyFn{out.depth, A});
  }
  v->sun_rendered = sun;
  if (options.crop_sun_view) {
    double lo = 0, hi = 0;
    if (!ex.FiniteRange(A, n, &lo, &hi)) lo = hi = 0;
    v->sun_rendered = d::SunCropOf(full_map, sun, main.width, main.height, lo, hi);
  }
  const AffineCamera& sr = v->sun_rendered;
  const long long ns = static_cast<long long>(sr.width) * sr.height;
  ImagePointers<float> sout;
  sout.depth = v->sun_altitude.Get(static_cast<std::size_t>(ns));
  sout.alpha = v->sun_alpha.Get(static_cast<std::size_t>(ns));
  ex.Render(s, sr, d::SunRenderOptions(options), sout, &v->sun_state);
  if (options.normalise_altitude)
    ex.Launch(ns, d::NormaliseByAlphaFn<float>{sout.depth, sout.alpha, sout.depth, eps});

  const ShadePlanes in{main.width, main.height, sr.width, sr.height, out.features, A, sout.depth};
  ex.Shade(SunMapOf(main, sr, "splat::RenderSatelliteView"), d::MakeShadeConstants<float>(radiometry, options), in,
           v->sun_pixel.Get(2 * un), v->sun_altitude_at_pixel.Get(un), v->visibility.Get(un),
           v->rendered.Get(3 * un));
}

// RenderSatelliteViewBackwardAdd for the forward in `v`: dL/dR (3 planes) and dL/dV (one plane, or null: zero) in
// E's memory, `main_output_grads` (optional, with geometry_outputs only) on the main render's raw altitude blend,
// alpha, normal and distortion; the surfels' gradients added into `add_into`, the main view's statistics into
// `stats` (optional). Returns the view's sums.
template <class E>
SatelliteViewSums RenderSatelliteViewBackwardAddOn(E& ex, const SurfelArrays& s, const Radiometry& radiometry,
                                                   const ImageFormationOptions& options, SatelliteViewOn<E>& v,
                                                   const float* grad_rendered, const float* grad_visibility,
                                                   const ImagePointers<const float>* main_output_grads,
                                                   const GradArrays& add_into, const DensifyStatArrays* stats) {
  namespace d = image_formation_detail;
  if (main_output_grads != nullptr && !options.geometry_outputs) {
    throw std::invalid_argument(
        "splat::RenderSatelliteViewBackward: main_output_grads needs ImageFormationOptions::geometry_outputs");
  }
  if (s.channels != v.channels) {
    throw std::invalid_argument("splat::RenderSatelliteViewBackward: the surfels are not the forward's");
  }
  const AffineCamera& main = v.main;
  const AffineCamera& sr = v.sun_rendered;
  const long long n = static_cast<long long>(main.width) * main.height;
  const long long ns = static_cast<long long>(sr.width) * sr.height;
  const std::size_t un = static_cast<std::size_t>(n), uns = static_cast<std::size_t>(ns);
  const float eps = static_cast<float>(kAltitudeAlphaEps);
  const SunMapCoeffs map = SunMapOf(main, sr, "splat::RenderSatelliteViewBackward");

  float* g_features = v.grad_features.Get(un * static_cast<std::size_t>(s.channels));
  if (s.channels > kAlbedoChannels) {
    ex.Launch((s.channels - kAlbedoChannels) * n, d::FillFn{g_features + kAlbedoChannels * un, 0.0f});
  }
  float* g_altitude = v.grad_altitude.Get(un);
  float* g_sun = v.grad_sun_altitude.Get(uns);
  double sums[kShadeSums];
  const ShadePlanes in{main.width,        main.height,          sr.width, sr.height, v.features.data(),
                       v.altitude.data(), v.sun_altitude.data()};
  ex.ShadeBackward(map, d::MakeShadeConstants<float>(radiometry, options), in, v.sun_pixel.data(),
                   v.sun_altitude_at_pixel.data(), v.visibility.data(), grad_rendered, grad_visibility,
                   options.receiver_gradient, options.deterministic, g_features, g_altitude, g_sun, sums);

  // The main render's output gradients: the albedo's, A's through its definition, the geometry terms'.
  ImagePointers<const float> mg;
  mg.features = g_features;
  float* g_alpha = nullptr;
  if (options.median_receiver) {
    mg.median = g_altitude;
  } else {
    if (options.normalise_altitude) {
      g_alpha = v.grad_alpha.Get(un);
      ex.Launch(n, d::NormaliseByAlphaBackwardFn<float>{v.altitude.data(), v.alpha.data(), g_altitude, g_altitude,
                                                        g_alpha, eps});
    }
    mg.depth = g_altitude;
    mg.alpha = g_alpha;
  }
  if (main_output_grads != nullptr) {
    const ImagePointers<const float>& go = *main_output_grads;
    if (go.depth != nullptr) {
      if (mg.depth != nullptr) {
        ex.Launch(n, d::AddFn{go.depth, g_altitude});
      } else {
        mg.depth = go.depth;
      }
    }
    if (go.alpha != nullptr) {
      if (g_alpha != nullptr) {
        ex.Launch(n, d::AddFn{go.alpha, g_alpha});
      } else {
        mg.alpha = go.alpha;
      }
    }
    mg.normal = go.normal;
    mg.distortion = go.distortion;
  }
  SatelliteViewSums out;
  out.b_main = ex.RenderBackwardAdd(s, main, d::MainRenderOptions(options), v.main_state, mg, add_into, stats);
  if (options.caster_gradient) {
    ImagePointers<const float> sg;
    sg.depth = g_sun;
    if (options.normalise_altitude) {
      float* g_sun_alpha = v.grad_sun_alpha.Get(uns);
      ex.Launch(ns, d::NormaliseByAlphaBackwardFn<float>{v.sun_altitude.data(), v.sun_alpha.data(), g_sun, g_sun,
                                                         g_sun_alpha, eps});
      sg.alpha = g_sun_alpha;
    }
    out.b_sun = ex.RenderBackwardAdd(s, sr, d::SunRenderOptions(options), v.sun_state, sg, add_into, nullptr);
  }
  // The sums in ShadeBackwardOnDevice's order: gain (row-major), bias, ambient, q.
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out.gain(i, j) = sums[3 * i + j];
    out.bias[i] = sums[9 + i];
    out.ambient[i] = sums[12 + i];
  }
  const Eigen::Vector2d q(sums[15], sums[16]);
  Eigen::Matrix2d K;
  K << map.K[0], map.K[1], map.K[2], map.K[3];
  out.b_main = out.b_main - K.transpose() * q;
  out.b_sun = out.b_sun + q;
  return out;
}

}  // namespace satsplat::splat
