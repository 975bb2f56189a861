#include "splat/camera.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <limits>
#include <stdexcept>

namespace satsplat::splat {
namespace {

// An oblique camera: 0.5 m per pixel, rows pointing south, looking down from the south-east.
AffineCamera Oblique() {
  AffineCamera c;
  c.W << 2.0, 0.5, -1.0, 0.25, -2.0, -0.5;
  c.b << 10.0, 12.0;
  c.width = 40;
  c.height = 30;
  return c;
}

TEST(AffineCamera, ProjectIsWPPlusB) {
  const AffineCamera c = Oblique();
  // (2 - 1 - 3 + 10, 0.25 + 4 - 1.5 + 12) by hand.
  EXPECT_LT((c.Project(Eigen::Vector3d(1, -2, 3)) - Eigen::Vector2d(8.0, 14.75)).norm(), 1e-12);
  EXPECT_EQ(c.Project(Eigen::Vector3d::Zero()), c.b);
}

TEST(AffineCamera, ViewDirectionIsTheDownwardUnitNullVectorAndDepthGrowsAlongIt) {
  const AffineCamera c = Oblique();
  const Eigen::Vector3d d = c.ViewDirection();
  EXPECT_NEAR(d.norm(), 1.0, 1e-15);
  EXPECT_LT(d.z(), 0.0);
  EXPECT_LT((c.W * d).norm(), 1e-12);  // every point of a viewing ray has the same pixel
  // w1 x w2 = (0.5 (-0.5) - (-1)(-2), (-1)(0.25) - 2 (-0.5), 2 (-2) - 0.5 (0.25)) = (-2.25, 0.75, -4.125).
  EXPECT_LT((d - Eigen::Vector3d(-2.25, 0.75, -4.125).normalized()).norm(), 1e-15);
  const Eigen::Vector3d p(3, 4, 5);
  EXPECT_NEAR(c.Depth(p + 2.0 * d) - c.Depth(p), 2.0, 1e-12);
  EXPECT_GT(c.Depth(Eigen::Vector3d(0, 0, 0)), c.Depth(Eigen::Vector3d(0, 0, 10)));  // lower is further
  // Flipping W's rows keeps the direction pointing down.
  AffineCamera flipped = c;
  flipped.W.row(0).swap(flipped.W.row(1));
  EXPECT_LT((flipped.ViewDirection() - d).norm(), 1e-15);
}

TEST(AffineCamera, CheckAndViewDirectionRejectABadCamera) {
  EXPECT_NO_THROW(Oblique().Check());
  AffineCamera c = Oblique();
  c.width = 0;
  EXPECT_THROW(c.Check(), std::invalid_argument);
  c = Oblique();
  c.height = -1;
  EXPECT_THROW(c.Check(), std::invalid_argument);
  c = Oblique();
  c.b.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(c.Check(), std::invalid_argument);
  c = Oblique();
  c.W(1, 2) = std::numeric_limits<double>::infinity();
  EXPECT_THROW(c.Check(), std::invalid_argument);
  c = Oblique();
  c.W.row(1) = 3.0 * c.W.row(0);  // rank 1
  EXPECT_THROW(c.Check(), std::invalid_argument);
  EXPECT_THROW(c.ViewDirection(), std::invalid_argument);
  EXPECT_THROW(AffineCamera{}.ViewDirection(), std::invalid_argument);
}

}  // namespace
}  // namespace satsplat::splat
