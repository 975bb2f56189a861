#include "geo/frame.h"

#include <gtest/gtest.h>

#include <cmath>

namespace satsplat::geo {
namespace {

TEST(Utm, ZoneChoiceAtBordersAndExceptions) {
  EXPECT_EQ(UtmZoneOf(-81.66, 30.35).zone, 17);
  EXPECT_EQ(UtmZoneOf(-81.66, 30.35).Epsg(), 32617);
  EXPECT_EQ(UtmZoneOf(-84.0001, 30.0).zone, 16);
  EXPECT_EQ(UtmZoneOf(-83.9999, 30.0).zone, 17);
  EXPECT_EQ(UtmZoneOf(-84.0, 30.0).zone, 17);  // a border belongs to the zone east of it
  EXPECT_EQ(UtmZoneOf(-180.0, 0.0).zone, 1);
  EXPECT_EQ(UtmZoneOf(180.0, 0.0).zone, 1);
  EXPECT_EQ(UtmZoneOf(179.9999, 0.0).zone, 60);
  EXPECT_EQ(UtmZoneOf(10.0, 60.0).zone, 32);  // southwest Norway
  EXPECT_EQ(UtmZoneOf(4.0, 60.0).zone, 32);
  EXPECT_EQ(UtmZoneOf(15.0, 78.0).zone, 33);  // Svalbard
  EXPECT_TRUE(UtmZoneOf(30.0, 0.0).north);
  EXPECT_FALSE(UtmZoneOf(30.0, -0.0001).north);
  EXPECT_EQ(UtmZoneOf(-58.38, -34.60).Epsg(), 32721);  // Buenos Aires
  EXPECT_ANY_THROW(UtmZoneOf(0.0, 85.0));
}

TEST(Utm, RoundTripBelowOneMillimetre) {
  const double pts[][2] = {{-81.66, 30.35}, {-58.38, -34.60}, {-83.9999, 30.0}, {151.2, -33.87}, {10.75, 59.91}};
  for (const auto& p : pts) {
    const TileFrame f = TileFrame::AtLonLat(p[0], p[1], 10.0);
    for (double dx : {-300.0, 0.0, 250.0}) {
      for (double dy : {-200.0, 0.0, 400.0}) {
        const Eigen::Vector3d t(dx, dy, 17.5);
        const Eigen::Vector3d llh = f.LonLatHFromTile(t);
        EXPECT_LT((f.TileFromLonLatH(llh) - t).norm(), 1e-3);
        EXPECT_DOUBLE_EQ(llh.z(), 27.5);
      }
    }
    EXPECT_LT(f.TileFromLonLatH({p[0], p[1], 10.0}).norm(), 1e-6);
  }
}

TEST(Utm, KnownCoordinate) {
  // A point on the central meridian of zone 17 at the equator: easting 500 km, northing 0.
  UtmProjection proj(UtmZone{17, true});
  const Eigen::Vector2d en = proj.Forward({-81.0, 0.0});
  EXPECT_NEAR(en.x(), 500000.0, 1e-6);
  EXPECT_NEAR(en.y(), 0.0, 1e-6);
  UtmProjection south(UtmZone{17, false});
  EXPECT_NEAR(south.Forward({-81.0, 0.0}).y(), 10000000.0, 1e-6);
}

TEST(Utm, MeridianConvergenceSign) {
  const TileFrame f = TileFrame::AtLonLat(-81.66, 30.35, 0.0);
  // West of the central meridian (-81) in the north, true north lies east (clockwise) of grid north.
  const double expected = -std::atan(std::tan((-81.66 + 81.0) * M_PI / 180) * std::sin(30.35 * M_PI / 180)) *
                          180 / M_PI;
  EXPECT_NEAR(f.MeridianConvergenceDeg(-81.66, 30.35), expected, 0.01);
  EXPECT_GT(f.MeridianConvergenceDeg(-81.66, 30.35), 0.0);
}

}  // namespace
}  // namespace satsplat::geo
