#include "splat/sun_camera.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>

namespace satsplat::splat {
namespace {

// The camera of the hand computations: 0.5 m per pixel, oblique, 31 x 20 pixels (odd width: the centred sun
// image puts the main view half a pixel off the sun image's grid).
AffineCamera Main() {
  AffineCamera c;
  c.W << 2.0, 0.5, -1.0, 0.25, -2.0, -0.5;
  c.b << 10.0, 12.0;
  c.width = 31;
  c.height = 20;
  return c;
}

TEST(SunCamera, AShadowLandsWhereTheSunRayMeetsTheGroundThenTheMainPixelPlusTheMargin) {
  const AffineCamera main = Main();
  // Sun due east at 45 deg: s = (cos 45, 0, sin 45) (s.y is cos(90 deg) in double, ~6e-17), so a point z above
  // the ground casts its shadow z metres to the west. p = (1, 2, 3) -> ground point g = (-2, 2, 0).
  const Eigen::Vector3d s = SunDirectionInTile(90.0, 45.0);
  const Eigen::Vector3d p(1, 2, 3);
  // Main pixel of g by hand: (2 (-2) + 0.5 (2) + 10, 0.25 (-2) - 2 (2) + 12) = (7, 7.5).
  EXPECT_LT((main.Project(Eigen::Vector3d(-2, 2, 0)) - Eigen::Vector2d(7.0, 7.5)).norm(), 1e-12);
  // Margin of 4 pixels on every side: (7 + 4, 7.5 + 4) in a 39 x 28 image.
  const AffineCamera margin = MakeSunCamera(main, s, 4);
  EXPECT_EQ(margin.width, 39);
  EXPECT_EQ(margin.height, 28);
  EXPECT_LT((margin.Project(p) - Eigen::Vector2d(11.0, 11.5)).norm(), 1e-12);
  // A sun image of 62 x 40 centred on the main view: offset ((62 - 31) / 2, (40 - 20) / 2) = (15.5, 10).
  const SunCamera centred = MakeSunCamera(main, s, 62, 40);
  EXPECT_EQ(centred.camera.width, 62);
  EXPECT_EQ(centred.camera.height, 40);
  EXPECT_EQ(centred.offset_px, Eigen::Vector2d(15.5, 10.0));
  EXPECT_LT((centred.camera.Project(p) - Eigen::Vector2d(22.5, 17.5)).norm(), 1e-12);
  // The margin form is the centred form with a sun image 2 margins larger, to the bit.
  const SunCamera same = MakeSunCamera(main, s, 39, 28);
  EXPECT_EQ(same.camera.W, margin.W);
  EXPECT_EQ(same.camera.b, margin.b);
  EXPECT_EQ(same.offset_px, Eigen::Vector2d(4.0, 4.0));
}

TEST(SunCamera, AGenericSunAndPointFollowTheRayByHand) {
  const AffineCamera main = Main();
  const double az = 210.0, el = 30.0;  // south-south-west, low
  const double deg = std::acos(-1.0) / 180.0;
  const Eigen::Vector3d s(std::sin(az * deg) * std::cos(el * deg), std::cos(az * deg) * std::cos(el * deg),
                          std::sin(el * deg));
  EXPECT_LT((SunDirectionInTile(az, el) - s).norm(), 1e-15);
  const Eigen::Vector3d p(-3.0, 5.0, 12.0);
  // Down the sun ray by t = z / s_z to z = 0, then the main camera, then the margin.
  const Eigen::Vector3d g = p - p.z() / s.z() * s;
  EXPECT_NEAR(g.z(), 0.0, 1e-12);
  // The shadow is h / tan(el) from the foot of the point, away from the sun.
  const Eigen::Vector3d foot(p.x(), p.y(), 0.0);
  EXPECT_NEAR((g - foot).norm(), p.z() / std::tan(el * deg), 1e-12);
  EXPECT_LT((g - foot).dot(s), 0.0);
  const int margin_px = 7;
  const AffineCamera sun = MakeSunCamera(main, s, margin_px);
  EXPECT_LT((sun.Project(p) - (main.W * g + main.b + Eigen::Vector2d(margin_px, margin_px))).norm(), 1e-12);
  // Points on one sun ray share a sun pixel; the sun camera looks from the sun into the scene.
  EXPECT_LT((sun.Project(p + 25.0 * s) - sun.Project(p)).norm(), 1e-12);
  EXPECT_LT((sun.ViewDirection() + s).norm(), 1e-12);
}

TEST(SunCamera, RejectsASunAtOrBelowTheHorizonAndASunImageSmallerThanTheMainOne) {
  const AffineCamera main = Main();
  EXPECT_THROW(MakeSunCamera(main, SunDirectionInTile(100.0, 0.0), 2), std::invalid_argument);
  EXPECT_THROW(MakeSunCamera(main, SunDirectionInTile(100.0, -5.0), 62, 40), std::invalid_argument);
  EXPECT_THROW(MakeSunCamera(main, Eigen::Vector3d(1, 0, 0.5 * kMinSunDirectionZ), 0), std::invalid_argument);
  EXPECT_NO_THROW(MakeSunCamera(main, Eigen::Vector3d(1, 0, 2 * kMinSunDirectionZ).normalized(), 0));
  EXPECT_THROW(MakeSunCamera(main, SunDirectionInTile(100.0, 40.0), -1), std::invalid_argument);
  EXPECT_THROW(MakeSunCamera(main, SunDirectionInTile(100.0, 40.0), 30, 40), std::invalid_argument);
  EXPECT_THROW(MakeSunCamera(main, SunDirectionInTile(100.0, 40.0), 31, 19), std::invalid_argument);
  EXPECT_NO_THROW(MakeSunCamera(main, SunDirectionInTile(100.0, 40.0), 31, 20));
}

}  // namespace
}  // namespace satsplat::splat
