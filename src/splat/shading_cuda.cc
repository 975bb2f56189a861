#include "splat/shading_cuda.h"

#include <algorithm>

#include "splat/rasterizer_cuda_kernels.h"
#include "splat/shading_cuda_kernels.h"

namespace satsplat::splat {

namespace {

ShadePlanes HostImages(const ShadeInputs<float>& in) {
  ShadePlanes h;
  h.width = in.altitude->width;
  h.height = in.altitude->height;
  h.sun_width = in.sun_altitude->width;
  h.sun_height = in.sun_altitude->height;
  h.albedo = in.albedo->data.data();  // channels 0..2 are the first three planes
  h.altitude = in.altitude->data.data();
  h.sun_altitude = in.sun_altitude->data.data();
  return h;
}

}  // namespace

Shaded<float> ShadeCuda(int device, const SunMapCoeffs& map, const ShadeConstants<float>& k,
                        const ShadeInputs<float>& in) {
  CheckShadeInputs(in, "splat::ShadeCuda");
  cuda_detail::SelectDevice(device);
  const int h = in.altitude->height, w = in.altitude->width;
  Shaded<float> out;
  out.sun_pixel = Image<float>(2, h, w);
  out.sun_altitude_at_pixel = Image<float>(1, h, w);
  out.visibility = Image<float>(1, h, w);
  out.rendered = Image<float>(3, h, w);
  cuda_detail::ShadeOnDevice(map, k, HostImages(in), out.sun_pixel.data.data(),
                             out.sun_altitude_at_pixel.data.data(), out.visibility.data.data(),
                             out.rendered.data.data());
  return out;
}

ShadeGrads<float> ShadeBackwardCuda(int device, const SunMapCoeffs& map, const ShadeConstants<float>& k,
                                    const ShadeInputs<float>& in, const ShadedView<float>& shaded,
                                    const Image<float>& grad_rendered, const Image<float>& grad_visibility,
                                    bool receiver_gradient, bool deterministic, int albedo_channels) {
  CheckShadeInputs(in, "splat::ShadeBackwardCuda");
  CheckShadeGradients(in, shaded, grad_rendered, grad_visibility, "splat::ShadeBackwardCuda");
  cuda_detail::SelectDevice(device);
  const int h = in.altitude->height, w = in.altitude->width;
  ShadeGrads<float> out;
  out.albedo = Image<float>(std::max(3, albedo_channels), h, w);
  out.altitude = Image<float>(1, h, w);
  out.sun_altitude = Image<float>(1, in.sun_altitude->height, in.sun_altitude->width);
  double sums[kShadeSums] = {};
  cuda_detail::ShadeBackwardOnDevice(
      map, k, HostImages(in), shaded.sun_pixel->data.data(), shaded.sun_altitude_at_pixel->data.data(),
      shaded.visibility->data.data(), grad_rendered.data.data(),
      grad_visibility.empty() ? nullptr : grad_visibility.data.data(), receiver_gradient, deterministic,
      out.albedo.data.data(), out.altitude.data.data(), out.sun_altitude.data.data(), sums);
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out.gain(i, j) = sums[3 * i + j];
    out.bias[i] = sums[9 + i];
    out.ambient[i] = sums[12 + i];
  }
  out.q = Eigen::Vector2d(sums[15], sums[16]);
  return out;
}

}  // namespace satsplat::splat
