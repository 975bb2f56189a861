// RenderModelView: the nadir novel view of a textured plane is its ortho render, tiles reproduce the one-shot
// render, and a training view is what the tile job renders for it (optim::Trainer::RenderView).

#include "render/view_render.h"

#include <gtest/gtest.h>

#include <cmath>

#include "geo/sun.h"
#include "optim/trainer.h"
#include "render/novel_views.h"
#include "render_scene.h"

namespace satsplat::render {
namespace {

float MaxAbsDiff(const splat::Image<float>& a, const splat::Image<float>& b) {
  EXPECT_EQ(a.data.size(), b.data.size());
  float m = 0;
  for (std::size_t i = 0; i < a.data.size() && i < b.data.size(); ++i)
    m = std::max(m, std::abs(a.data[i] - b.data[i]));
  return m;
}

TEST(ViewRender, NadirZoomOneViewOfAPlaneIsTheOrthoRender) {
  const splat::Surfels<float> plane = testing::TexturedPlane();
  // The ortho camera of the DSM export (jobs/model_dsm.cc) over [-8, 8]^2 at 0.5 m.
  const double g = 0.5, x0 = -8, y1 = 8;
  splat::AffineCamera ortho;
  ortho.W << 1 / g, 0, 0, 0, -1 / g, 0;
  ortho.b = Eigen::Vector2d(-(x0 + 0.5 * g) / g, (y1 - 0.5 * g) / g);
  ortho.width = ortho.height = 32;
  const splat::AffineCamera view = ViewCamera(Eigen::Vector3d(0, 0, 0), {0, 90, 1}, g, 32, 32);
  RenderSettings st;
  ViewLighting light;  // no sun, identity radiometry: R = albedo
  const RenderedModelView a = RenderModelView(plane, view, light, st);
  splat::RenderOptions ro;
  const splat::RenderOutputs<float> b = splat::Render<float>(plane, ortho, ro);
  EXPECT_EQ(MaxAbsDiff(a.rgb, b.features), 0.0f);
  // The texture itself: pixels over the dark checker squares are darker in red than those over the light ones.
  double dark = 0, light_sum = 0;
  int n_dark = 0, n_light = 0;
  for (int r = 0; r < 32; ++r)
    for (int c = 0; c < 32; ++c) {
      const double x = -8 + (c + 0.5) * g, y = 8 - (r + 0.5) * g;
      const bool is_dark = (int(std::floor(x / 2)) + int(std::floor(y / 2))) % 2 == 0;
      (is_dark ? dark : light_sum) += a.rgb.at(0, r, c);
      ++(is_dark ? n_dark : n_light);
    }
  EXPECT_LT(dark / n_dark + 0.2, light_sum / n_light);
  // Altitude 0 where opaque; the plane covers the view.
  for (std::size_t p = 0; p < a.alpha.data.size(); ++p) {
    EXPECT_GT(a.alpha.data[p], 0.9f);
    EXPECT_NEAR(a.altitude.data[p], 0.0f, 1e-4f);
  }
}

TEST(ViewRender, TiledRenderEqualsOneShot) {
  const splat::Surfels<float> scene = testing::TexturedPlane(8.0, true);
  splat::Radiometry rad;
  rad.gain = Eigen::Vector3d(1.1, 0.9, 1.0).asDiagonal();
  rad.bias = Eigen::Vector3d(0.02, -0.01, 0.0);
  rad.ambient = Eigen::Vector3d::Constant(0.3);
  for (const bool with_sun : {true, false}) {
    ViewLighting light{with_sun ? std::optional<Eigen::Vector3d>(geo::SunDirection(135, 35)) : std::nullopt, rad};
    const splat::AffineCamera cam = ViewCamera(Eigen::Vector3d(0, 0, 1), {30, 60, 1.5}, 0.5, 45, 38);
    RenderSettings one;
    one.tile_px = 0;
    RenderSettings tiled;
    tiled.tile_px = 16;  // 3 x 3 tiles, the last ones partial
    const RenderedModelView a = RenderModelView(scene, cam, light, one);
    const RenderedModelView b = RenderModelView(scene, cam, light, tiled);
    EXPECT_LT(MaxAbsDiff(a.rgb, b.rgb), 1e-5f) << with_sun;
    EXPECT_LT(MaxAbsDiff(a.altitude, b.altitude), 1e-4f) << with_sun;
    EXPECT_LT(MaxAbsDiff(a.alpha, b.alpha), 1e-5f) << with_sun;
    if (with_sun) {
      // The block casts a shadow: some pixels are darker than the unshadowed albedo allows.
      const RenderedModelView lit = RenderModelView(scene, cam, {std::nullopt, rad}, one);
      int shadowed = 0;
      for (std::size_t p = 0; p < a.rgb.plane(); ++p) shadowed += a.rgb.data[p] < 0.7f * lit.rgb.data[p] ? 1 : 0;
      EXPECT_GT(shadowed, 10);
    }
  }
}

TEST(ViewRender, TrainingViewIsTheTileJobsRender) {
  const splat::Surfels<float> scene = testing::TexturedPlane(8.0, true);
  optim::TrainingView v;
  v.name = "img";
  v.camera = ViewCamera(Eigen::Vector3d(0, 0, 0), {200, 70, 1}, 0.5, 40, 36);
  v.sun_dir_in_tile = geo::SunDirection(120, 40);
  v.target = splat::Image<float>(3, 36, 40, 0.5f);
  optim::SceneModel model;
  model.surfels = scene;
  splat::Radiometry rad;
  rad.gain = Eigen::Vector3d(0.95, 1.05, 1.0).asDiagonal();
  rad.bias = Eigen::Vector3d(0.01, 0.0, -0.02);
  rad.ambient = Eigen::Vector3d(0.4, 0.35, 0.3);
  model.radiometry = {rad};
  model.camera_offsets_px = {Eigen::Vector2d(0.3, -0.4)};
  const optim::OptimiseOptions opts;
  const optim::Trainer trainer({v}, model, opts, 8.0, 0.5);
  const splat::Image<float> job = trainer.RenderView(0);

  splat::AffineCamera cam = v.camera;
  cam.b += model.camera_offsets_px[0];
  RenderSettings st;
  st.formation = optim::ImageFormationOptionsOf(opts);
  st.sun_margin_factor = opts.sun_margin_factor;
  st.tile_px = 0;
  const RenderedModelView mine = RenderModelView(scene, cam, {v.sun_dir_in_tile, rad}, st);
  EXPECT_EQ(MaxAbsDiff(mine.rgb, job), 0.0f);
  st.tile_px = 16;
  EXPECT_LT(MaxAbsDiff(RenderModelView(scene, cam, {v.sun_dir_in_tile, rad}, st).rgb, job), 1e-5f);
}

}  // namespace
}  // namespace satsplat::render
