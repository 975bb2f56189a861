// The views of satsplat render: the novel camera where the paper's formula (eq. generate_camera) puts it, its
// nadir limit, orbits and zoom steps.

#include "render/novel_views.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "util/error.h"

namespace satsplat::render {
namespace {

Eigen::Vector3d F(double az_deg, double el_deg) {
  const double t = el_deg * M_PI / 180, p = az_deg * M_PI / 180;
  return {-std::cos(t) * std::sin(p), -std::cos(t) * std::cos(p), std::sin(t)};
}

TEST(NovelViews, OrbitCamerasAreWhereTheFormulaPutsThem) {
  const Eigen::Vector3d target(3, -5, 12);
  const double gsd = 0.5, zoom = 2.5, el = 40;
  const auto views = OrbitViews(8, el, zoom, 10);
  ASSERT_EQ(views.size(), 8u);
  for (int k = 0; k < 8; ++k) {
    const ViewAngles& v = views[std::size_t(k)];
    EXPECT_DOUBLE_EQ(v.azimuth_deg, 10 + 45.0 * k);
    EXPECT_DOUBLE_EQ(v.elevation_deg, el);
    EXPECT_DOUBLE_EQ(v.zoom, zoom);
    const splat::AffineCamera c = ViewCamera(target, v, gsd, 64, 48);
    const Eigen::Vector3d f = F(v.azimuth_deg, el);
    const Eigen::Vector3d u = f.cross(Eigen::Vector3d(0, 0, -1)).normalized(), w = u.cross(f);
    EXPECT_LT((c.W.row(0).transpose() - zoom / gsd * u).norm(), 1e-12);
    EXPECT_LT((c.W.row(1).transpose() - zoom / gsd * w).norm(), 1e-12);
    // The target in the middle of the image; the camera looks along -f (from the camera into the scene).
    EXPECT_LT((c.Project(target) - Eigen::Vector2d(31.5, 23.5)).norm(), 1e-9);
    EXPECT_LT((c.ViewDirection() + f).norm(), 1e-12);
    EXPECT_LT((c.Project(target + 7.0 * f) - c.Project(target)).norm(), 1e-9);
    // One metre along u is zoom / gsd pixels to the right.
    EXPECT_NEAR((c.Project(target + u) - c.Project(target)).x(), zoom / gsd, 1e-9);
  }
}

TEST(NovelViews, NadirIsTheLimitAndTheOrthoCameraAtAzimuthZero) {
  const Eigen::Vector3d target(1, 2, 3);
  for (double az : {0.0, 37.0, 200.0}) {
    const splat::AffineCamera nadir = ViewCamera(target, {az, 90, 1.5}, 0.5, 40, 30);
    const splat::AffineCamera near = ViewCamera(target, {az, 90 - 1e-7, 1.5}, 0.5, 40, 30);
    EXPECT_LT((nadir.W - near.W).norm(), 1e-6) << az;
    EXPECT_LT((nadir.b - near.b).norm(), 1e-5) << az;
  }
  const splat::AffineCamera ortho = ViewCamera(Eigen::Vector3d::Zero(), {0, 90, 1}, 0.5, 32, 32);
  Eigen::Matrix<double, 2, 3> W;
  W << 2, 0, 0, 0, -2, 0;
  EXPECT_EQ(ortho.W, W);
  EXPECT_EQ(ortho.b, Eigen::Vector2d(15.5, 15.5));
}

TEST(NovelViews, ZoomStepsAreGeometric) {
  const auto z = ZoomSteps({30, 60, 8}, 4);
  ASSERT_EQ(z.size(), 4u);
  EXPECT_DOUBLE_EQ(z[0].zoom, 1);
  EXPECT_NEAR(z[1].zoom, 2, 1e-12);
  EXPECT_NEAR(z[2].zoom, 4, 1e-12);
  EXPECT_NEAR(z[3].zoom, 8, 1e-12);
  EXPECT_DOUBLE_EQ(z[3].azimuth_deg, 30);
}

TEST(NovelViews, BadAnglesAreErrors) {
  EXPECT_THROW(CheckViewAngles({0, 0, 1}), Error);
  EXPECT_THROW(CheckViewAngles({0, 90.5, 1}), Error);
  EXPECT_THROW(CheckViewAngles({0, 45, 0}), Error);
  EXPECT_THROW(CheckViewAngles({0, 45, -2}), Error);
  EXPECT_THROW(CheckViewAngles({NAN, 45, 1}), Error);
  EXPECT_NO_THROW(CheckViewAngles({0, 90, 1}));
  EXPECT_THROW(OrbitViews(0, 45, 1), Error);
  EXPECT_THROW(ZoomSteps({0, 45, 4}, 1), Error);
}

}  // namespace
}  // namespace satsplat::render
