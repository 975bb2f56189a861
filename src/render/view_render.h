#pragma once
// A view of a surfel model through any affine camera with the satellite image formation (splat/image_formation.h:
// shadows from the model's own sun render, per-image radiometry), rendered in square pixel tiles so that the
// rasterizer's per-pixel state stays bounded for large views; the tiles reproduce the one-shot render.

#include <Eigen/Core>
#include <optional>

#include "splat/image_formation.h"
#include "splat/rasterizer.h"
#include "splat/surfels.h"

namespace satsplat::render {

// Side of the pixel tiles a large view is rendered in: 512 px, a quarter of the paper's 1024 x 1024 novel views
// (section "Novel View Sampling"), whose rasterizer state (per-pixel contributor lists) and sun image (2x the
// footprint) stay within a few hundred MB for a tile's surfels. 0 in RenderSettings::tile_px: one shot.
inline constexpr int kRenderTilePx = 512;
// Sun view size over the main view (EOGS renders twice the footprint; optimise.sun_margin_factor).
inline constexpr double kSunMarginFactor = 2.0;

struct RenderSettings {
  splat::ImageFormationOptions formation;  // rho, altitude normalisation, median receiver (the model's config)
  double sun_margin_factor = kSunMarginFactor;
  int tile_px = kRenderTilePx;  // 0: one shot
};

// The sun and the radiometry of a view. No sun: no shadows, R = C albedo + c (the image formation with V = 1).
struct ViewLighting {
  std::optional<Eigen::Vector3d> sun_dir_in_tile;  // unit vector towards the sun, tile frame
  splat::Radiometry radiometry;
};

struct RenderedModelView {
  splat::Image<float> rgb;       // R, 3 x H x W, the images' scale (digital number / 255)
  splat::Image<float> altitude;  // A, 1 x H x W, tile-frame z of the surface seen (blend / alpha)
  splat::Image<float> alpha;     // 1 x H x W
};

// Renders the view. One shot, it is exactly what the tile job computes for a training view
// (optim::Trainer::RenderView: sun camera geo::MakeSunCamera with the margin factor). In tiles, each tile renders
// its own part of the one-shot sun image: the tile moved by every displacement -z W (s_x / s_z, s_y / s_z, 1) of
// a sun pixel from its main pixel over the altitudes z that the surfels span (view_render.cc): the
// result equals the one-shot render up to float rounding. Throws satsplat::Error for a camera that is not valid,
// surfels with fewer than 3 channels or a sun below the horizon.
RenderedModelView RenderModelView(const splat::Surfels<float>& surfels, const splat::AffineCamera& camera,
                                  const ViewLighting& lighting, const RenderSettings& settings = {});

}  // namespace satsplat::render
