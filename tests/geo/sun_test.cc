#include "geo/sun.h"

#include <gtest/gtest.h>

#include "fixture.h"
#include "util/error.h"

namespace satsplat::geo {
namespace {

double AngleDiff(double a, double b) {
  double d = std::fmod(a - b + 540.0, 360.0) - 180.0;
  return std::abs(d);
}

TEST(Solar, NrelSpaTestVectorWithoutRefraction) {
  // Reda & Andreas (2004), the SPA test case: 2003-10-17 12:30:30 local time at UTC-7, lat 39.742476,
  // lon -105.1786, 1830.14 m. Topocentric azimuth 194.340241 deg; elevation without refraction 39.872046 deg
  // (zenith 50.111622 with refraction).
  const auto t = ParseUtcTime("2003-10-17T19:30:30Z");
  ASSERT_TRUE(t);
  const SolarPosition s = ComputeSolarPosition(*t, -105.1786, 39.742476, 1830.14);
  EXPECT_NEAR(s.azimuth_deg, 194.340241, 0.02);
  EXPECT_NEAR(s.zenith_deg(), 90.0 - 39.872046, 0.02);
}

TEST(Solar, MatchesTheJaxFixtureMetadata) {
  const io::SatImage im = testing::JaxFixture();
  ASSERT_TRUE(im.acquisition_time);
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (const auto& p : im.footprint_lonlat) c += p / double(im.footprint_lonlat.size());
  const SolarPosition s = ComputeSolarPosition(*im.acquisition_time, c.x(), c.y());
  EXPECT_LT(AngleDiff(s.azimuth_deg, *im.sun_azimuth_deg), 0.3);
  EXPECT_NEAR(s.elevation_deg, *im.sun_elevation_deg, 0.3);
}

TEST(Solar, NightAndNoonAreSane) {
  const auto noon = ParseUtcTime("2020-06-21T12:00:00Z");
  const SolarPosition s = ComputeSolarPosition(*noon, 0.0, 23.44);  // Tropic of Cancer at the solstice
  EXPECT_GT(s.elevation_deg, 89.0);
  const auto midnight = ParseUtcTime("2020-06-21T00:00:00Z");
  EXPECT_LT(ComputeSolarPosition(*midnight, 0.0, 45.0).elevation_deg, 0.0);
}

TEST(Sun, DirectionConvention) {
  EXPECT_LT((SunDirection(90.0, 0.0) - Eigen::Vector3d(1, 0, 0)).norm(), 1e-12);    // east
  EXPECT_LT((SunDirection(180.0, 0.0) - Eigen::Vector3d(0, -1, 0)).norm(), 1e-12);  // south
  EXPECT_LT((SunDirection(0.0, 90.0) - Eigen::Vector3d(0, 0, 1)).norm(), 1e-12);
  const Eigen::Vector2d back = SunAnglesFromDirection(SunDirection(150.3, 50.8));
  EXPECT_NEAR(back.x(), 150.3, 1e-9);
  EXPECT_NEAR(back.y(), 50.8, 1e-9);
}

TEST(SunCamera, PoleShadowTipLiesHOverTanElevationAwayFromTheSun) {
  splat::AffineCamera main;
  main.W << 2.0, 0.1, -0.3, 0.05, -2.0, -0.4;  // oblique 0.5 m/px view
  main.b << 64.0, 64.0;
  main.width = 128;
  main.height = 128;
  const double az = 150.3, el = 50.8, h = 20.0;
  const Eigen::Vector3d s = SunDirection(az, el);
  const splat::SunCamera sun = MakeSunCamera(main, s);
  EXPECT_EQ(sun.camera.width, 256);
  const Eigen::Vector3d foot(3.0, -4.0, 0.0), top = foot + Eigen::Vector3d(0, 0, h);
  // The tip of the shadow on the ground plane: h / tan(el) from the foot, away from the sun.
  const Eigen::Vector3d tip = foot - h / std::tan(el * M_PI / 180) * Eigen::Vector3d(s.x(), s.y(), 0).normalized();
  EXPECT_NEAR((tip - foot).norm(), h / std::tan(el * M_PI / 180), 1e-12);
  EXPECT_LT((tip - foot).dot(s), 0.0);
  // The sun camera sees the pole's top where the main camera sees the shadow tip.
  EXPECT_LT((sun.camera.Project(top) - (main.Project(tip) + sun.offset_px)).norm(), 1e-9);
  // Ground points are where the main camera puts them.
  EXPECT_LT((sun.camera.Project(foot) - (main.Project(foot) + sun.offset_px)).norm(), 1e-9);
  // The sun camera looks along the sun ray, downwards.
  EXPECT_NEAR(sun.camera.ViewDirection().dot(-s), 1.0, 1e-9);
  // The paper's form with phi = 90 - az: the x shift per metre of height is cos(phi) / tan(el).
  const double phi = (90.0 - az) * M_PI / 180;
  const Eigen::Vector3d flat = top - h * Eigen::Vector3d(std::cos(phi) / std::tan(el * M_PI / 180),
                                                         std::sin(phi) / std::tan(el * M_PI / 180), 1.0);
  EXPECT_LT((flat - tip).norm(), 1e-9);
  EXPECT_THROW(MakeSunCamera(main, SunDirection(10, -5)), Error);
}

TEST(SunCamera, MarginFactorSizesTheSunImageAndCentresTheMainViewInIt) {
  splat::AffineCamera main;
  main.W << 2.0, 0.5, -1.0, 0.25, -2.0, -0.5;
  main.b << 10.0, 12.0;
  main.width = 31;
  main.height = 20;
  const Eigen::Vector3d s = SunDirection(210.0, 30.0);
  // Factor 2 (the default): 62 x 40, the main view (62 - 31) / 2 = 15.5 and (40 - 20) / 2 = 10 pixels in.
  const splat::SunCamera twice = MakeSunCamera(main, s);
  EXPECT_EQ(twice.camera.width, 62);
  EXPECT_EQ(twice.camera.height, 40);
  EXPECT_EQ(twice.offset_px, Eigen::Vector2d(15.5, 10.0));
  // It is splat's sun camera for that image size, to the bit.
  const splat::SunCamera direct = splat::MakeSunCamera(main, s, 62, 40);
  EXPECT_EQ(twice.camera.W, direct.camera.W);
  EXPECT_EQ(twice.camera.b, direct.camera.b);
  // Factor 1.5: ceil(46.5) x 30 = 47 x 30, offset (8, 5).
  const splat::SunCamera wider = MakeSunCamera(main, s, SunCameraOptions{1.5});
  EXPECT_EQ(wider.camera.width, 47);
  EXPECT_EQ(wider.camera.height, 30);
  EXPECT_EQ(wider.offset_px, Eigen::Vector2d(8.0, 5.0));
  EXPECT_THROW(MakeSunCamera(main, s, SunCameraOptions{0.9}), Error);
}

}  // namespace
}  // namespace satsplat::geo
