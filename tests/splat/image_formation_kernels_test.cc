// The satellite image formation over an executor (image_formation_kernels.h) run on the host
// (host_raster_executor.h): the sequence the device runs, against the CPU image formation, to the bit (both run
// the same functions on the same floats in the same order).
#include "splat/image_formation_kernels.h"

#include <gtest/gtest.h>

#include <stdexcept>

#include "splat/host_raster_executor.h"
#include "splat/image_formation_parity.h"
#include "test_main.h"

namespace satsplat::splat {
namespace {

using testing::HostRasterExecutor;
using View = SatelliteViewOn<HostRasterExecutor>;

SurfelArrays ArraysOf(const Surfels<float>& s) {
  return {s.size(),         s.channels(),        s.means_in_tile.data(),
          s.quats.data(),   s.log_scales.data(), s.opacity_logits.data(),
          s.features.data()};
}

Image<float> ImageOf(const float* p, int channels, int height, int width) {
  Image<float> img(channels, height, width);
  std::copy_n(p, img.data.size(), img.data.data());
  return img;
}

testing::SatelliteRun HostRun(const testing::SatelliteCase& c) {
  HostRasterExecutor ex;
  View v;
  const SurfelArrays s = ArraysOf(c.surfels);
  RenderSatelliteViewOn(ex, s, c.main, c.sun, c.radiometry, c.options, &v);
  testing::SatelliteRun r;
  const int h = c.main.height, w = c.main.width;
  const AffineCamera& sr = v.sun_rendered;
  r.view.sun_rendered = sr;
  r.view.rendered = ImageOf(v.rendered.data(), 3, h, w);
  r.view.visibility = ImageOf(v.visibility.data(), 1, h, w);
  r.view.altitude = ImageOf(v.altitude.data(), 1, h, w);
  r.view.alpha = ImageOf(v.alpha.data(), 1, h, w);
  r.view.sun_altitude = ImageOf(v.sun_altitude.data(), 1, sr.height, sr.width);
  r.view.sun_alpha = ImageOf(v.sun_alpha.data(), 1, sr.height, sr.width);
  r.view.sun_pixel = ImageOf(v.sun_pixel.data(), 2, h, w);
  r.view.sun_altitude_at_pixel = ImageOf(v.sun_altitude_at_pixel.data(), 1, h, w);
  if (c.options.geometry_outputs) {
    r.view.main_geometry.depth = ImageOf(v.depth.data(), 1, h, w);
    r.view.main_geometry.alpha = ImageOf(v.alpha.data(), 1, h, w);
    r.view.main_geometry.normal = ImageOf(v.normal.data(), 3, h, w);
    r.view.main_geometry.distortion = ImageOf(v.distortion.data(), 1, h, w);
  }
  r.grads.surfels = c.grad_start;
  r.stats = c.stats_start;
  Surfels<float>& g = r.grads.surfels;
  const GradArrays into{g.means_in_tile.data(),
                        g.quats.data(),
                        g.log_scales.data(),
                        g.opacity_logits.data(),
                        g.features.data(),
                        nullptr,
                        nullptr};
  const DensifyStatArrays stats{r.stats.grad2d_norm_sum.data(), r.stats.visible_count.data()};
  ImagePointers<const float> geometry;
  geometry.depth = c.geometry_grads.depth.empty() ? nullptr : c.geometry_grads.depth.data.data();
  geometry.alpha = c.geometry_grads.alpha.empty() ? nullptr : c.geometry_grads.alpha.data.data();
  geometry.normal = c.geometry_grads.normal.empty() ? nullptr : c.geometry_grads.normal.data.data();
  geometry.distortion = c.geometry_grads.distortion.empty() ? nullptr : c.geometry_grads.distortion.data.data();
  const SatelliteViewSums sums =
      RenderSatelliteViewBackwardAddOn(ex, s, c.radiometry, c.options, v, c.grad_rendered.data.data(),
                                       c.grad_visibility.empty() ? nullptr : c.grad_visibility.data.data(),
                                       c.with_geometry_grads ? &geometry : nullptr, into, &stats);
  r.grads.gain = sums.gain;
  r.grads.bias = sums.bias;
  r.grads.ambient = sums.ambient;
  r.grads.b_main = sums.b_main;
  r.grads.b_sun = sums.b_sun;
  return r;
}

TEST(ImageFormationKernels, TheHostRunIsTheCpuImageFormationToTheBit) {
  testing::ExpectSatelliteParity(HostRun, satsplat::testing::TestSeed(), 0.0, 0.0);
}

TEST(ImageFormationKernels, RejectsGeometryGradientsWithoutGeometryOutputs) {
  testing::SatelliteCase c = testing::SatelliteCases(satsplat::testing::TestSeed())[0];
  ASSERT_FALSE(c.options.geometry_outputs);
  c.with_geometry_grads = true;
  c.geometry_grads.depth = Image<float>(1, c.main.height, c.main.width);
  EXPECT_THROW(HostRun(c), std::invalid_argument);
}

}  // namespace
}  // namespace satsplat::splat
