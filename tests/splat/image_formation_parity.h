#pragma once
// The checks of an implementation of the satellite image formation against the CPU's (RenderSatelliteView and
// RenderSatelliteViewBackwardAdd, float), shared by the host run of image_formation_kernels.h's sequence
// (image_formation_kernels_test.cc) and the device's (image_formation_cuda_test.cc): every image of the view, the
// sun crop, the geometry outputs, the surfels' gradients added into a non-zero start, the view's sums and the
// densification statistics, over the receivers (median, normalised blend, raw blend), with and without the crop,
// the geometry terms' gradients, dL/dV, the caster's gradient and a fourth feature channel.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "splat/image_formation.h"
#include "splat/sun_camera.h"
#include "splat/test_scenes.h"

namespace satsplat::splat::testing {

struct SatelliteCase {
  std::string name;
  Surfels<float> surfels;
  AffineCamera main, sun;
  Radiometry radiometry;
  ImageFormationOptions options;
  Image<float> grad_rendered, grad_visibility;  // dL/dV empty: zero
  bool with_geometry_grads = false;
  OutputGrads<float> geometry_grads;  // on the raw blend, alpha, normal, distortion (with_geometry_grads)
  Surfels<float> grad_start;          // what the surfels' gradients are added into
  DensifyStats stats_start;
};

// What an implementation returns: the view's images (its render states empty), the gradients (surfels: start +
// the view's) and the statistics (start + the view's).
struct SatelliteRun {
  SatelliteView<float> view;
  SatelliteViewGrads<float> grads;
  DensifyStats stats;
};
using SatelliteImplementation = std::function<SatelliteRun(const SatelliteCase&)>;

inline SatelliteRun CpuSatelliteRun(const SatelliteCase& c) {
  SatelliteRun r;
  r.view = RenderSatelliteView<float>(c.surfels, c.main, c.sun, c.radiometry, c.options);
  r.grads.surfels = c.grad_start;
  r.stats = c.stats_start;
  RenderSatelliteViewBackwardAdd<float>(c.surfels, c.main, c.sun, c.radiometry, c.options, r.view, c.grad_rendered,
                                        c.grad_visibility, &r.grads, &r.stats,
                                        c.with_geometry_grads ? &c.geometry_grads : nullptr);
  return r;
}

inline std::vector<SatelliteCase> SatelliteCases(std::uint64_t seed) {
  std::vector<SatelliteCase> cases;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  const auto random_like = [&](const Image<float>& like, float scale) {
    Image<float> g(like.channels, like.height, like.width);
    for (float& v : g.data) v = scale * u(rng);
    return g;
  };
  for (int k = 0; k < 8; ++k) {
    SatelliteCase c;
    const int receiver = k % 3;  // 0 median, 1 normalised blend, 2 raw blend
    c.name = std::string(receiver == 0   ? "median"
                         : receiver == 1 ? "normalised blend"
                                         : "raw blend") +
             (k >= 3 ? ", whole sun view" : "") + (k == 4 || k == 7 ? ", geometry gradients" : "") +
             (k == 5 ? ", no caster gradient, no dL/dV" : "") +
             (k == 6 ? ", 4 channels, no receiver gradient" : "");
    c.main = TestCamera(48 + 8 * (k % 2), 40);
    c.sun = MakeSunCamera(c.main, SunDirectionInTile(100.0 + 20 * k, 40.0 + 3 * k), 24);
    SceneOptions so;
    so.count = 250;
    so.channels = k == 6 ? 4 : 3;
    so.z_max = 10.0;
    c.surfels = RandomScene(c.main, so, seed + std::uint64_t(k)).Cast<float>();
    c.radiometry.gain << 0.9, 0.05, 0.0, 0.02, 1.1, -0.03, 0.0, 0.04, 0.95;
    c.radiometry.bias << 0.01, -0.02, 0.03;
    c.radiometry.ambient << 0.4, 0.45, 0.5;
    c.options.median_receiver = receiver == 0;
    c.options.normalise_altitude = receiver != 2;
    c.options.crop_sun_view = k < 3;
    c.options.geometry_outputs = k == 4 || k == 7;
    c.options.caster_gradient = k != 5;
    c.options.receiver_gradient = k != 6;
    const SatelliteView<float> v = RenderSatelliteView<float>(c.surfels, c.main, c.sun, c.radiometry, c.options);
    c.grad_rendered = random_like(v.rendered, 0.5f);
    if (k != 5) c.grad_visibility = random_like(v.visibility, 0.2f);
    if (c.options.geometry_outputs) {
      c.with_geometry_grads = true;
      c.geometry_grads.depth = random_like(v.main_geometry.depth, 0.05f);
      c.geometry_grads.alpha = random_like(v.main_geometry.alpha, 0.1f);
      c.geometry_grads.normal = random_like(v.main_geometry.normal, 0.1f);
      c.geometry_grads.distortion = random_like(v.main_geometry.distortion, 0.1f);
    }
    c.grad_start = Surfels<float>(c.surfels.size(), c.surfels.channels());
    c.grad_start.SetZero();
    for (int i = 0; i < c.surfels.size(); i += 7) c.grad_start.means_in_tile.row(i).setConstant(0.25f);
    c.stats_start.Reset(c.surfels.size());
    for (int i = 0; i < c.surfels.size(); i += 5) {
      c.stats_start.grad2d_norm_sum[std::size_t(i)] = 0.5;
      c.stats_start.visible_count[std::size_t(i)] = 2;
    }
    cases.push_back(std::move(c));
  }
  return cases;
}

// max |got - cpu| <= relative * max(1e-30, max |cpu|); relative 0 asks for the CPU's values to the bit.
template <typename A, typename B>
void ExpectNear(const std::string& what, const A& got, const B& cpu, std::size_t n, double relative) {
  double scale = 0, worst = 0;
  for (std::size_t i = 0; i < n; ++i) {
    scale = std::max(scale, std::abs(double(cpu[i])));
    worst = std::max(worst, std::abs(double(got[i]) - double(cpu[i])));
  }
  EXPECT_LE(worst, relative * scale) << what << ": largest difference " << worst << " of " << scale;
}
inline void ExpectNearImage(const std::string& what, const Image<float>& got, const Image<float>& cpu,
                            double relative) {
  ASSERT_EQ(got.data.size(), cpu.data.size()) << what;
  ASSERT_FALSE(cpu.empty()) << what;
  ExpectNear(what, got.data, cpu.data, cpu.data.size(), relative);
}
template <typename M>
void ExpectNearMatrix(const std::string& what, const M& got, const M& cpu, double relative) {
  ASSERT_EQ(got.size(), cpu.size()) << what;
  ExpectNear(what, got.data(), cpu.data(), std::size_t(cpu.size()), relative);
}

// `image` relative to the images (float); `sums` relative to the view's sums, which add every pixel's terms (the
// device's order differs from the CPU's).
inline void ExpectSatelliteParity(const SatelliteImplementation& impl, std::uint64_t seed, double image,
                                  double sums) {
  for (const SatelliteCase& c : SatelliteCases(seed)) {
    SCOPED_TRACE(c.name);
    const SatelliteRun cpu = CpuSatelliteRun(c), got = impl(c);
    const SatelliteView<float>&a = got.view, &b = cpu.view;
    EXPECT_EQ(a.sun_rendered.width, b.sun_rendered.width);
    EXPECT_EQ(a.sun_rendered.height, b.sun_rendered.height);
    EXPECT_EQ(a.sun_rendered.b, b.sun_rendered.b);
    ExpectNearImage("R", a.rendered, b.rendered, image);
    ExpectNearImage("V", a.visibility, b.visibility, image);
    ExpectNearImage("A", a.altitude, b.altitude, image);
    ExpectNearImage("alpha", a.alpha, b.alpha, image);
    ExpectNearImage("S", a.sun_altitude, b.sun_altitude, image);
    ExpectNearImage("sun alpha", a.sun_alpha, b.sun_alpha, image);
    ExpectNearImage("q", a.sun_pixel, b.sun_pixel, image);
    ExpectNearImage("D_sun", a.sun_altitude_at_pixel, b.sun_altitude_at_pixel, image);
    if (c.options.geometry_outputs) {
      ExpectNearImage("raw blend", a.main_geometry.depth, b.main_geometry.depth, image);
      ExpectNearImage("geometry alpha", a.main_geometry.alpha, b.main_geometry.alpha, image);
      ExpectNearImage("normal", a.main_geometry.normal, b.main_geometry.normal, image);
      ExpectNearImage("distortion", a.main_geometry.distortion, b.main_geometry.distortion, image);
    }
    const Surfels<float>&ga = got.grads.surfels, &gb = cpu.grads.surfels;
    ExpectNearMatrix("dL/dmeans", ga.means_in_tile, gb.means_in_tile, image);
    ExpectNearMatrix("dL/dquats", ga.quats, gb.quats, image);
    ExpectNearMatrix("dL/dlog_scales", ga.log_scales, gb.log_scales, image);
    ExpectNearMatrix("dL/dopacity", ga.opacity_logits, gb.opacity_logits, image);
    ExpectNearMatrix("dL/dfeatures", ga.features, gb.features, image);
    ExpectNearMatrix("dL/dgain", got.grads.gain, cpu.grads.gain, sums);
    ExpectNearMatrix("dL/dbias", got.grads.bias, cpu.grads.bias, sums);
    ExpectNearMatrix("dL/dambient", got.grads.ambient, cpu.grads.ambient, sums);
    ExpectNearMatrix("dL/db_main", got.grads.b_main, cpu.grads.b_main, sums);
    ExpectNearMatrix("dL/db_sun", got.grads.b_sun, cpu.grads.b_sun, sums);
    ExpectNear("|dL/dx0| sums", got.stats.grad2d_norm_sum, cpu.stats.grad2d_norm_sum,
               cpu.stats.grad2d_norm_sum.size(), sums);
    EXPECT_EQ(got.stats.visible_count, cpu.stats.visible_count);
  }
}

}  // namespace satsplat::splat::testing
