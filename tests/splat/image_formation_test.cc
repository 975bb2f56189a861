#include "splat/image_formation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

#include "splat/sun_camera.h"
#include "splat/test_scenes.h"
#include "test_main.h"

namespace satsplat::splat {
namespace {

// A nadir view of 64 x 64 pixels at 0.5 m over [-16, 16]^2 m of the tile (north up).
AffineCamera NadirCamera() {
  AffineCamera main;
  main.W << 2.0, 0.0, 0.0, 0.0, -2.0, 0.0;
  main.b = Eigen::Vector2d(32.0, 32.0);
  main.width = main.height = 64;
  return main;
}

TEST(SunCamera, DirectionConvention) {
  // Azimuth clockwise from north: 0 = north (+y), 90 = east (+x).
  EXPECT_TRUE(SunDirectionInTile(0.0, 0.0).isApprox(Eigen::Vector3d(0, 1, 0), 1e-12));
  EXPECT_TRUE(SunDirectionInTile(90.0, 0.0).isApprox(Eigen::Vector3d(1, 0, 0), 1e-12));
  EXPECT_TRUE(SunDirectionInTile(123.0, 90.0).isApprox(Eigen::Vector3d(0, 0, 1), 1e-9));
  const Eigen::Vector3d s = SunDirectionInTile(200.0, 35.0);
  EXPECT_NEAR(s.norm(), 1.0, 1e-12);
  EXPECT_NEAR(std::asin(s.z()), 35.0 * M_PI / 180.0, 1e-12);
}

TEST(SunCamera, SlidesAlongTheSunRayAndOrdersFromTheSun) {
  const AffineCamera main = testing::TestCamera(30, 20);
  const Eigen::Vector3d s = SunDirectionInTile(135.0, 50.0);
  const AffineCamera sun = MakeSunCamera(main, s, 5);
  EXPECT_EQ(sun.width, 40);
  EXPECT_EQ(sun.height, 30);
  // Every point of one sun ray lands on the same sun pixel; a ground point lands where the main camera puts it.
  const Eigen::Vector3d ground(3.0, -2.0, 0.0);
  const Eigen::Vector2d q_ground = sun.W * ground + sun.b;
  EXPECT_TRUE(q_ground.isApprox(main.W * ground + main.b + Eigen::Vector2d(5, 5), 1e-12));
  EXPECT_TRUE((sun.W * (ground + 7.0 * s) + sun.b).isApprox(q_ground, 1e-12));
  // The view direction of the sun camera points away from the sun: front = nearest the sun.
  EXPECT_TRUE(sun.ViewDirection().isApprox(-s, 1e-12));
  EXPECT_THROW(MakeSunCamera(main, Eigen::Vector3d(1, 0, -0.1), 0), std::invalid_argument);
}

// The paper's eq. sun_camera_Bxy with its angle phi counter-clockwise from east: phi = 90 deg - azimuth.
TEST(SunCamera, MatchesThePapersMatrix) {
  const AffineCamera main = testing::TestCamera(30, 20);
  const double azimuth = 140.0, elevation = 55.0;
  const double phi = (90.0 - azimuth) * M_PI / 180.0, theta = elevation * M_PI / 180.0;
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  M(0, 2) = std::cos(phi) / std::tan(theta);
  M(1, 2) = std::sin(phi) / std::tan(theta);
  M(2, 2) = 1.0;
  const Eigen::Matrix<double, 2, 3> paper = main.W * (Eigen::Matrix3d::Identity() - M);
  const AffineCamera sun = MakeSunCamera(main, SunDirectionInTile(azimuth, elevation), 0);
  EXPECT_TRUE(sun.W.isApprox(paper, 1e-12));
}

// Opaque ground at z = 0 (0.5 m pixels, nadir) and a 10 m pole at the origin, sun from the east at 45 deg:
// the pole's shadow falls on the ground to the west, from x = 0 to x = -10 m.
TEST(ImageFormation, PoleCastsItsShadowWhereGeometrySays) {
  const AffineCamera main = NadirCamera();
  const Eigen::Vector3d sun_dir = SunDirectionInTile(90.0, 45.0);
  const AffineCamera sun = MakeSunCamera(main, sun_dir, 24);

  const int ground_n = 61;  // 1 m grid over [-30, 30]^2
  const int pole_n = 20;
  Surfels<double> s(ground_n * ground_n + pole_n, 3);
  int i = 0;
  for (int gy = 0; gy < ground_n; ++gy) {
    for (int gx = 0; gx < ground_n; ++gx, ++i) {
      s.means_in_tile.row(i) << gx - 30.0, gy - 30.0, 0.0;
      s.quats.row(i) << 1.0, 0.0, 0.0, 0.0;
      s.log_scales.row(i) << std::log(0.6), std::log(0.6);
      s.opacity_logits[i] = 6.0;
      s.features.row(i) << 0.8, 0.8, 0.8;
    }
  }
  // Pole: vertical surfels (t_u = up, t_v = north) stacked every 0.5 m up to 10 m.
  Eigen::Matrix3d R;
  R.col(0) = Eigen::Vector3d(0, 0, 1);
  R.col(1) = Eigen::Vector3d(0, 1, 0);
  R.col(2) = R.col(0).cross(R.col(1));
  const Eigen::Vector4d q_pole = testing::QuatFromRotation(R);
  for (int k = 0; k < pole_n; ++k, ++i) {
    s.means_in_tile.row(i) << 0.0, 0.0, 0.25 + 0.5 * k;
    s.quats.row(i) = q_pole.transpose();
    s.log_scales.row(i) << std::log(0.35), std::log(0.4);
    s.opacity_logits[i] = 6.0;
    s.features.row(i) << 0.3, 0.3, 0.3;
  }
  const Radiometry radiometry;  // identity gain, zero bias, ambient 0.5
  const SatelliteView<float> v =
      RenderSatelliteView(s.Cast<float>(), main, sun, radiometry, ImageFormationOptions{});
  auto col_of = [&](double x) { return static_cast<int>(std::lround(main.b.x() + 2.0 * x)); };
  const int pole_row = 32;  // y = 0
  // In the shadow (x = -4 .. -9 m): the sun sees the pole at altitude -x above the ground, V = exp(-0.4 * -x).
  for (double x : {-4.0, -6.0, -9.0}) {
    const float vis = v.visibility.at(0, pole_row, col_of(x));
    EXPECT_NEAR(vis, std::exp(-kShadowDensity * -x), 0.12) << "x = " << x;
    EXPECT_LT(v.rendered.at(0, pole_row, col_of(x)), 0.8f * 0.7f) << "x = " << x;
  }
  // Lit: east of the pole, beyond its tip (x < -10.5), and north/south of it.
  for (double x : {3.0, 8.0, -12.0, -14.0}) {
    EXPECT_GT(v.visibility.at(0, pole_row, col_of(x)), 0.97f) << "x = " << x;
    EXPECT_NEAR(v.rendered.at(0, pole_row, col_of(x)), 0.8f, 0.03f) << "x = " << x;
  }
  for (int r : {pole_row - 8, pole_row + 8}) EXPECT_GT(v.visibility.at(0, r, col_of(-6.0)), 0.97f);
  // The shadow is a thin line along -x: count shadowed pixels per row.
  int shadowed = 0;
  for (int r = 0; r < main.height; ++r)
    for (int c = 0; c < main.width; ++c) shadowed += v.visibility.at(0, r, c) < 0.5f ? 1 : 0;
  EXPECT_GT(shadowed, 12);   // at least the 20-pixel long core
  EXPECT_LT(shadowed, 120);  // and no more than a thin band
}

// A flat roof casts no shadow on itself, however transparent parts of it are: the shadow test compares the
// altitudes of the surface (blend / alpha), not the raw blends, which shrink with alpha and differ between the
// main and sun views where the opacity varies (issue 5: speckled pseudo-shadows on partly covered pixels).
TEST(ImageFormation, PartlyTransparentFlatRoofCastsNoShadow) {
  const AffineCamera main = NadirCamera();
  const AffineCamera sun = MakeSunCamera(main, SunDirectionInTile(270.0, 40.0), 24);
  const int n = 61;  // 1 m grid over [-30, 30]^2 at 10 m
  Surfels<double> s(n * n, 3);
  for (int gy = 0, i = 0; gy < n; ++gy) {
    for (int gx = 0; gx < n; ++gx, ++i) {
      s.means_in_tile.row(i) << gx - 30.0, gy - 30.0, 10.0;
      s.quats.row(i) << 1.0, 0.0, 0.0, 0.0;
      s.log_scales.row(i) << std::log(0.6), std::log(0.6);
      // Opaque west of x = 0, semi-transparent east of it.
      s.opacity_logits[i] = gx < 30 ? 6.0 : -1.0;
      s.features.row(i) << 0.8, 0.8, 0.8;
    }
  }
  // The median receiver (the default) and the alpha-normalised blend both see the roof at its altitude.
  for (const bool median : {true, false}) {
    SCOPED_TRACE(median ? "median receiver" : "normalised blend");
    ImageFormationOptions o;
    o.median_receiver = median;
    const SatelliteView<float> v = RenderSatelliteView(s.Cast<float>(), main, sun, Radiometry{}, o);
    float alpha_min = 1.0f, vis_min = 1.0f;
    for (int r = 8; r < main.height - 8; ++r)
      for (int c = 8; c < main.width - 8; ++c) {
        alpha_min = std::min(alpha_min, v.alpha.at(0, r, c));
        vis_min = std::min(vis_min, v.visibility.at(0, r, c));
        EXPECT_NEAR(v.altitude.at(0, r, c), 10.0f, 0.01f) << "row " << r << " col " << c;
      }
    ASSERT_LT(alpha_min, 0.8f) << "part of the roof must be semi-transparent for this test to mean anything";
    EXPECT_GT(vis_min, 0.99f);
  }
  // The raw blends (normalise_altitude = false, the blend as receiver) shade the semi-transparent half: what the
  // normalisation removes.
  ImageFormationOptions raw;
  raw.normalise_altitude = false;
  raw.median_receiver = false;
  const SatelliteView<float> r = RenderSatelliteView(s.Cast<float>(), main, sun, Radiometry{}, raw);
  float raw_vis_min = 1.0f;
  for (int row = 8; row < main.height - 8; ++row)
    for (int c = 8; c < main.width - 8; ++c) raw_vis_min = std::min(raw_vis_min, r.visibility.at(0, row, c));
  EXPECT_LT(raw_vis_min, 0.9f);
}

// The shadow bias epsilon: a roof of slightly tilted surfels shades itself in speckles (the sun and main views
// meet each tilted disc at altitudes a few centimetres apart), which epsilon removes; a real shadow keeps its
// place and darkens by exp(-rho (D - A - epsilon)).
TEST(ImageFormation, ShadowBiasRemovesSelfShadowingAndKeepsCastShadows) {
  const AffineCamera main = NadirCamera();
  const AffineCamera sun = MakeSunCamera(main, SunDirectionInTile(90.0, 45.0), 24);
  const int n = 61;  // 1 m grid over [-30, 30]^2
  Surfels<double> s(n * n + 1, 3);
  std::mt19937_64 rng(satsplat::testing::TestSeed());
  std::uniform_real_distribution<double> tilt(-0.12, 0.12);  // radians
  int i = 0;
  for (int gy = 0; gy < n; ++gy) {
    for (int gx = 0; gx < n; ++gx, ++i) {
      s.means_in_tile.row(i) << gx - 30.0, gy - 30.0, 0.0;
      const Eigen::Vector3d axis(tilt(rng), tilt(rng), 0.0);
      const Eigen::Matrix3d R = Eigen::AngleAxisd(axis.norm(), axis.normalized()).toRotationMatrix();
      s.quats.row(i) = testing::QuatFromRotation(R).transpose();
      s.log_scales.row(i) << std::log(0.6), std::log(0.6);
      s.opacity_logits[i] = 6.0;
      s.features.row(i) << 0.8, 0.8, 0.8;
    }
  }
  // A small flat block 6 m up at the centre, east of which (the sun is in the east) the ground is lit and west of
  // which its shadow falls.
  s.means_in_tile.row(i) << 0.0, 0.0, 6.0;
  s.quats.row(i) << 1.0, 0.0, 0.0, 0.0;
  s.log_scales.row(i) << std::log(1.5), std::log(1.5);
  s.opacity_logits[i] = 6.0;
  s.features.row(i) << 0.8, 0.8, 0.8;
  ImageFormationOptions biased;
  biased.shadow_bias_m = 0.5;
  const SatelliteView<double> v0 = RenderSatelliteView(s, main, sun, Radiometry{}, ImageFormationOptions{});
  const SatelliteView<double> v1 = RenderSatelliteView(s, main, sun, Radiometry{}, biased);
  // The lit ground (east half, away from the block): speckles without the bias, none with it.
  double min0 = 1, min1 = 1;
  for (int r = 8; r < 56; ++r)
    for (int c = 44; c < 56; ++c) {
      min0 = std::min(min0, v0.visibility.at(0, r, c));
      min1 = std::min(min1, v1.visibility.at(0, r, c));
    }
  EXPECT_LT(min0, 0.99) << "the tilted surfels must shade themselves for this test to mean anything";
  EXPECT_DOUBLE_EQ(min1, 1.0);
  // The block's shadow on the ground 6 m west of it (the 45-degree sun ray from there meets 6 m at the block's
  // centre), at both biases: V = exp(-rho max(0, D - A - epsilon)).
  const int r = 32, c = 32 - 12;
  const double excess = v0.sun_altitude_at_pixel.at(0, r, c) - v0.altitude.at(0, r, c);
  ASSERT_GT(excess, 4.0);
  EXPECT_NEAR(v0.visibility.at(0, r, c), std::exp(-kShadowDensity * excess), 1e-12);
  EXPECT_NEAR(v1.visibility.at(0, r, c), std::exp(-kShadowDensity * (excess - 0.5)), 1e-12);
  EXPECT_LT(v1.visibility.at(0, r, c), 0.3);
}

// max |a - b| / max |b| over two Eigen arrays of one shape.
template <typename M>
double MatrixRelError(const M& a, const M& b) {
  const double scale = b.cwiseAbs().maxCoeff();
  const double err = (a - b).cwiseAbs().maxCoeff();
  return scale > 0 ? err / scale : err;
}

// The sun view cropped to what the shading reads (crop_sun_view, the default) against the whole sun image: the
// same image formation and gradients up to float rounding, on a sun image of twice
// the main view's footprint (the trainer's) of which the crop is a fraction.
TEST(ImageFormation, TheCroppedSunViewShadesAsTheWholeOne) {
  const AffineCamera main = testing::TestCamera(64, 56);
  const AffineCamera sun = MakeSunCamera(main, SunDirectionInTile(130.0, 45.0), 32);
  testing::SceneOptions so;
  so.count = 300;
  so.channels = 3;
  so.z_max = 10.0;
  const Surfels<float> s = testing::RandomScene(main, so, satsplat::testing::TestSeed()).Cast<float>();
  Radiometry r;
  r.ambient << 0.4, 0.45, 0.5;
  for (const int mode : {0, 1, 2}) {
    SCOPED_TRACE(mode == 0 ? "median receiver" : mode == 1 ? "normalised blend" : "raw blend");
    ImageFormationOptions crop;
    crop.median_receiver = mode == 0;
    crop.normalise_altitude = mode != 2;
    ImageFormationOptions whole = crop;
    whole.crop_sun_view = false;
    const SatelliteView<float> a = RenderSatelliteView(s, main, sun, r, crop);
    const SatelliteView<float> b = RenderSatelliteView(s, main, sun, r, whole);
    EXPECT_EQ(b.sun_rendered.width, sun.width);
    EXPECT_LT(a.sun_rendered.width * a.sun_rendered.height, sun.width * sun.height / 2) << "the case must crop";
    int shadowed = 0;
    for (float v : b.visibility.data) shadowed += v < 0.99f ? 1 : 0;
    EXPECT_GT(shadowed, 50);
    // Not to the bit: the crop's pixel coordinates are smaller numbers, rounded to float differently.
    EXPECT_LT(testing::RelMaxError(a.rendered.data, b.rendered.data), 1e-5);
    EXPECT_LT(testing::RelMaxError(a.visibility.data, b.visibility.data), 1e-5);
    EXPECT_LT(testing::RelMaxError(a.sun_altitude_at_pixel.data, b.sun_altitude_at_pixel.data), 1e-5);
    const Image<float> dR = testing::PatternImage(a.rendered, 5, 0.1f, -0.2f);
    const Image<float> dV = testing::PatternImage(a.visibility, 3, 0.1f, -0.1f);
    SatelliteViewGrads<float> ga, gb;
    RenderSatelliteViewBackward(s, main, sun, r, crop, a, dR, dV, &ga);
    RenderSatelliteViewBackward(s, main, sun, r, whole, b, dR, dV, &gb);
    EXPECT_LT(MatrixRelError(ga.surfels.means_in_tile, gb.surfels.means_in_tile), 1e-4);
    EXPECT_LT(MatrixRelError(ga.surfels.log_scales, gb.surfels.log_scales), 1e-4);
    EXPECT_LT(MatrixRelError(ga.surfels.opacity_logits, gb.surfels.opacity_logits), 1e-4);
    EXPECT_LT(MatrixRelError(ga.surfels.features, gb.surfels.features), 1e-4);
    // dL/db sums every pixel's term, which cancel: the float sums in another order differ more.
    EXPECT_LT((ga.b_sun - gb.b_sun).norm(), 1e-3 * std::max(1.0, gb.b_sun.norm()));
    EXPECT_LT((ga.b_main - gb.b_main).norm(), 1e-3 * std::max(1.0, gb.b_main.norm()));
    EXPECT_LT((ga.ambient - gb.ambient).norm(), 1e-5 * std::max(1.0, gb.ambient.norm()));
  }
}

TEST(ImageFormation, RejectsTooFewAlbedoChannels) {
  const AffineCamera main = testing::TestCamera(16, 16);
  const AffineCamera sun = MakeSunCamera(main, SunDirectionInTile(100, 50), 2);
  Surfels<float> s(1, 2);
  s.SetZero();
  s.quats(0, 0) = 1;
  EXPECT_THROW(RenderSatelliteView(s, main, sun, Radiometry{}, ImageFormationOptions{}), std::invalid_argument);
}

}  // namespace
}  // namespace satsplat::splat
