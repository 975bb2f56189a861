#include "render/view_render.h"

#include <algorithm>
#include <cmath>

#include "geo/sun.h"
#include "util/error.h"

namespace satsplat::render {
namespace {

using Img = splat::Image<float>;

// Reach of a surfel's support beyond its centre in units of its larger scale: the rasterizer skips alpha below
// 1/255, so a surfel of opacity <= 1 draws within sqrt(2 ln 255) = 3.33 sigma; 3.5 rounds it up.
constexpr double kSupportSigmas = 3.5;
// Pixels added each side to the shadow reach of a tile's sun image: one for the bilinear sample's second tap, one
// for rounding.
constexpr int kSunTileSlackPx = 2;

// The view without shadows: R = C albedo + c, A = blend / (alpha + eps) (as the image formation normalises it).
RenderedModelView RenderUnshadowed(const splat::Surfels<float>& s, const splat::AffineCamera& cam,
                                   const ViewLighting& light, const RenderSettings& st) {
  splat::RenderOptions ro;
  ro.features = ro.alpha = ro.depth = true;
  ro.median = st.formation.median_receiver;
  ro.depth_measure = splat::DepthMeasure::kAltitude;
  ro.backend = st.formation.backend;
  const splat::RenderOutputs<float> out = splat::Render<float>(s, cam, ro);
  RenderedModelView v;
  v.rgb = Img(3, cam.height, cam.width);
  v.altitude = Img(1, cam.height, cam.width);
  v.alpha = out.alpha;
  const std::size_t plane = v.alpha.plane();
  const splat::Radiometry& rad = light.radiometry;
  for (std::size_t p = 0; p < plane; ++p) {
    const Eigen::Vector3d a(out.features.data[p], out.features.data[plane + p], out.features.data[2 * plane + p]);
    const Eigen::Vector3d r = rad.gain * a + rad.bias;
    for (int c = 0; c < 3; ++c) v.rgb.data[std::size_t(c) * plane + p] = float(r[c]);
    const float alpha = out.alpha.data[p];
    v.altitude.data[p] = st.formation.median_receiver ? out.median.data[p]
                         : st.formation.normalise_altitude
                             ? float(out.depth.data[p] / (alpha + splat::kAltitudeAlphaEps))
                             : out.depth.data[p];
  }
  return v;
}

RenderedModelView RenderShadowed(const splat::Surfels<float>& s, const splat::AffineCamera& cam,
                                 const splat::AffineCamera& sun, const ViewLighting& light,
                                 const RenderSettings& st) {
  const splat::SatelliteView<float> sv =
      splat::RenderSatelliteView<float>(s, cam, sun, light.radiometry, st.formation);
  return {sv.rendered, sv.altitude, sv.alpha};
}

void Paste(const Img& tile, int c0, int r0, Img* full) {
  for (int ch = 0; ch < tile.channels; ++ch)
    for (int r = 0; r < tile.height; ++r)
      for (int c = 0; c < tile.width; ++c) full->at(ch, r0 + r, c0 + c) = tile.at(ch, r, c);
}

}  // namespace

RenderedModelView RenderModelView(const splat::Surfels<float>& surfels, const splat::AffineCamera& camera,
                                  const ViewLighting& light, const RenderSettings& st) {
  try {
    camera.Check();
  } catch (const std::invalid_argument& e) {
    Fail("render: invalid view camera: {}", e.what());
  }
  SATSPLAT_CHECK(surfels.channels() >= splat::kAlbedoChannels, "render: surfels need {} albedo channels, have {}",
                 splat::kAlbedoChannels, surfels.channels());
  SATSPLAT_CHECK(st.tile_px >= 0, "render: tile size must be >= 0, got {}", st.tile_px);
  std::optional<splat::SunCamera> sun;
  if (light.sun_dir_in_tile) sun = geo::MakeSunCamera(camera, *light.sun_dir_in_tile, {st.sun_margin_factor});
  const bool one_shot = st.tile_px == 0 || (camera.width <= st.tile_px && camera.height <= st.tile_px);
  if (one_shot) {
    return sun ? RenderShadowed(surfels, camera, sun->camera, light, st)
               : RenderUnshadowed(surfels, camera, light, st);
  }
  // Where the sun pixels of a tile can fall: q(x) = x + offset - A(x) v with v = W (s_x / s_z, s_y / s_z, 1) and
  // A(x) within [z_lo, z_hi], the altitudes the surfels' supports span (and 0: the raw or normalised blend
  // shrinks towards the frame's z = 0 where alpha < 1).
  Eigen::Vector2d shift_lo = Eigen::Vector2d::Zero(), shift_hi = Eigen::Vector2d::Zero();
  if (sun) {
    double z_lo = 0, z_hi = 0;
    for (int i = 0; i < surfels.size(); ++i) {
      const double sigma = std::exp(double(surfels.log_scales.row(i).maxCoeff()));
      const double z = surfels.means_in_tile(i, 2);
      z_lo = std::min(z_lo, z - kSupportSigmas * sigma);
      z_hi = std::max(z_hi, z + kSupportSigmas * sigma);
    }
    const Eigen::Vector3d& sd = *light.sun_dir_in_tile;
    const Eigen::Vector2d v = camera.W * Eigen::Vector3d(sd.x() / sd.z(), sd.y() / sd.z(), 1.0);
    shift_lo = (-z_lo * v).cwiseMin(-z_hi * v) - Eigen::Vector2d::Constant(kSunTileSlackPx);
    shift_hi = (-z_lo * v).cwiseMax(-z_hi * v) + Eigen::Vector2d::Constant(kSunTileSlackPx);
  }
  RenderedModelView full{Img(3, camera.height, camera.width), Img(1, camera.height, camera.width),
                         Img(1, camera.height, camera.width)};
  for (int r0 = 0; r0 < camera.height; r0 += st.tile_px) {
    for (int c0 = 0; c0 < camera.width; c0 += st.tile_px) {
      splat::AffineCamera tile = camera;
      tile.width = std::min(st.tile_px, camera.width - c0);
      tile.height = std::min(st.tile_px, camera.height - r0);
      tile.b -= Eigen::Vector2d(c0, r0);
      RenderedModelView part;
      if (sun) {
        // The tile's part of the one-shot sun image, on the same pixel grid (integer offsets only).
        const splat::AffineCamera& s = sun->camera;
        const Eigen::Vector2d lo = Eigen::Vector2d(c0, r0) + sun->offset_px + shift_lo;
        const Eigen::Vector2d hi =
            Eigen::Vector2d(c0 + tile.width - 1, r0 + tile.height - 1) + sun->offset_px + shift_hi;
        const int sc0 = std::max(0, int(std::floor(lo.x()))), sr0 = std::max(0, int(std::floor(lo.y())));
        const int sc1 = std::min(s.width - 1, int(std::ceil(hi.x())));
        const int sr1 = std::min(s.height - 1, int(std::ceil(hi.y())));
        splat::AffineCamera sun_tile = s;
        sun_tile.b -= Eigen::Vector2d(sc0, sr0);
        sun_tile.width = sc1 - sc0 + 1;
        sun_tile.height = sr1 - sr0 + 1;
        part = RenderShadowed(surfels, tile, sun_tile, light, st);
      } else {
        part = RenderUnshadowed(surfels, tile, light, st);
      }
      Paste(part.rgb, c0, r0, &full.rgb);
      Paste(part.altitude, c0, r0, &full.altitude);
      Paste(part.alpha, c0, r0, &full.alpha);
    }
  }
  return full;
}

}  // namespace satsplat::render
