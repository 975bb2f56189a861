#pragma once
// The executor of image_formation_kernels.h on the host: host_executor.h's element kernels and buffers, the CPU
// rasterizer and shading behind the executor's render and shade calls (the surfels and images copied into the
// CPU's types). The image formation's sequence as the device runs it, checked where there is no device.
#include <Eigen/Core>
#include <algorithm>
#include <cstddef>

#include "host_executor.h"
#include "splat/raster_arrays.h"
#include "splat/rasterizer.h"
#include "splat/shading.h"

namespace satsplat::splat::testing {

class HostRasterExecutor : public satsplat::testing::HostExecutor {
 public:
  struct RasterState {
    Surfels<float> surfels;
    RenderState<float> state;
  };

  void Render(const SurfelArrays& s, const AffineCamera& camera, const RenderOptions& options,
              const ImagePointers<float>& out, RasterState* st) {
    st->surfels = ToSurfels(s);
    RenderOptions cpu = options;
    cpu.backend = nullptr;
    const RenderOutputs<float> o = splat::Render<float>(st->surfels, camera, cpu, &st->state);
    CopyOut(o.features, out.features);
    CopyOut(o.depth, out.depth);
    CopyOut(o.alpha, out.alpha);
    CopyOut(o.normal, out.normal);
    CopyOut(o.distortion, out.distortion);
    CopyOut(o.median, out.median);
  }

  Eigen::Vector2d RenderBackwardAdd(const SurfelArrays& s, const AffineCamera& camera,
                                    const RenderOptions& options, const RasterState& st,
                                    const ImagePointers<const float>& og, const GradArrays& add_into,
                                    const DensifyStatArrays* stats) {
    RenderOptions cpu = options;
    cpu.backend = nullptr;
    const int n = s.count, c = s.channels;
    const std::size_t un = static_cast<std::size_t>(n);
    OutputGrads<float> g;
    g.features = In(og.features, c, camera);
    g.depth = In(og.depth, 1, camera);
    g.alpha = In(og.alpha, 1, camera);
    g.normal = In(og.normal, 3, camera);
    g.distortion = In(og.distortion, 1, camera);
    g.median = In(og.median, 1, camera);
    Surfels<float> target(n, c);
    std::copy_n(add_into.means, 3 * un, target.means_in_tile.data());
    std::copy_n(add_into.quats, 4 * un, target.quats.data());
    std::copy_n(add_into.log_scales, 2 * un, target.log_scales.data());
    std::copy_n(add_into.opacity_logits, un, target.opacity_logits.data());
    std::copy_n(add_into.features, un * static_cast<std::size_t>(c), target.features.data());
    DensifyStats ds;
    if (stats != nullptr) {
      ds.grad2d_norm_sum.assign(stats->grad2d_norm_sum, stats->grad2d_norm_sum + n);
      ds.visible_count.assign(stats->visible_count, stats->visible_count + n);
    }
    Eigen::Vector2d b = Eigen::Vector2d::Zero();
    splat::RenderBackwardAdd<float>(st.surfels, camera, cpu, st.state, g, &target, &b,
                                    stats != nullptr ? &ds : nullptr);
    std::copy_n(target.means_in_tile.data(), 3 * un, add_into.means);
    std::copy_n(target.quats.data(), 4 * un, add_into.quats);
    std::copy_n(target.log_scales.data(), 2 * un, add_into.log_scales);
    std::copy_n(target.opacity_logits.data(), un, add_into.opacity_logits);
    std::copy_n(target.features.data(), un * static_cast<std::size_t>(c), add_into.features);
    if (stats != nullptr) {
      std::copy(ds.grad2d_norm_sum.begin(), ds.grad2d_norm_sum.end(), stats->grad2d_norm_sum);
      std::copy(ds.visible_count.begin(), ds.visible_count.end(), stats->visible_count);
    }
    return b;
  }

  void Shade(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in, float* sun_pixel,
             float* sun_altitude_at_pixel, float* visibility, float* rendered) {
    const Image<float> albedo = Plane(in.albedo, 3, in.height, in.width);
    const Image<float> altitude = Plane(in.altitude, 1, in.height, in.width);
    const Image<float> sun = Plane(in.sun_altitude, 1, in.sun_height, in.sun_width);
    const Shaded<float> s = ShadeCpu(map, k, ShadeInputs<float>{&albedo, &altitude, &sun});
    CopyOut(s.sun_pixel, sun_pixel);
    CopyOut(s.sun_altitude_at_pixel, sun_altitude_at_pixel);
    CopyOut(s.visibility, visibility);
    CopyOut(s.rendered, rendered);
  }

  void ShadeBackward(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in,
                     const float* sun_pixel, const float* sun_altitude_at_pixel, const float* visibility,
                     const float* grad_rendered, const float* grad_visibility, bool receiver_gradient,
                     bool /*deterministic: the CPU's order always*/, float* grad_albedo, float* grad_altitude,
                     float* grad_sun_altitude, double sums[kShadeSums]) {
    const int h = in.height, w = in.width;
    const Image<float> albedo = Plane(in.albedo, 3, h, w);
    const Image<float> altitude = Plane(in.altitude, 1, h, w);
    const Image<float> sun = Plane(in.sun_altitude, 1, in.sun_height, in.sun_width);
    const Image<float> q = Plane(sun_pixel, 2, h, w), d = Plane(sun_altitude_at_pixel, 1, h, w);
    const Image<float> v = Plane(visibility, 1, h, w), gr = Plane(grad_rendered, 3, h, w);
    const Image<float> gv = grad_visibility != nullptr ? Plane(grad_visibility, 1, h, w) : Image<float>();
    const ShadeGrads<float> g = ShadeBackwardCpu(map, k, ShadeInputs<float>{&albedo, &altitude, &sun},
                                                 ShadedView<float>{&q, &d, &v}, gr, gv, receiver_gradient, 3);
    CopyOut(g.albedo, grad_albedo);
    CopyOut(g.altitude, grad_altitude);
    CopyOut(g.sun_altitude, grad_sun_altitude);
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) sums[3 * i + j] = g.gain(i, j);
      sums[9 + i] = g.bias[i];
      sums[12 + i] = g.ambient[i];
    }
    sums[15] = g.q[0];
    sums[16] = g.q[1];
  }

 private:
  static Surfels<float> ToSurfels(const SurfelArrays& s) {
    Surfels<float> out(s.count, s.channels);
    const std::size_t n = static_cast<std::size_t>(s.count);
    std::copy_n(s.means, 3 * n, out.means_in_tile.data());
    std::copy_n(s.quats, 4 * n, out.quats.data());
    std::copy_n(s.log_scales, 2 * n, out.log_scales.data());
    std::copy_n(s.opacity_logits, n, out.opacity_logits.data());
    if (s.features != nullptr)
      std::copy_n(s.features, n * static_cast<std::size_t>(s.channels), out.features.data());
    return out;
  }
  static Image<float> Plane(const float* p, int c, int h, int w) {
    Image<float> img(c, h, w);
    std::copy_n(p, img.data.size(), img.data.data());
    return img;
  }
  static Image<float> In(const float* p, int c, const AffineCamera& cam) {
    return p != nullptr ? Plane(p, c, cam.height, cam.width) : Image<float>();
  }
  static void CopyOut(const Image<float>& img, float* dst) {
    if (dst != nullptr && !img.empty()) std::copy(img.data.begin(), img.data.end(), dst);
  }
};

}  // namespace satsplat::splat::testing
