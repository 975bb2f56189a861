#include "refine/sampler.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>

#include "geo/sun.h"
#include "util/error.h"

namespace satsplat::refine {
namespace {

// Jacksonville (DFC2019's JAX tiles), a 128 m tile whose box is not centred on the frame's origin.
SceneSite Site() {
  SceneSite s;
  s.centre = {10.0, -6.0};
  s.half_extent_m = 64.0;
  s.target_altitude_m = 3.0;
  s.source_gsd_m = 0.5;
  s.lon_deg = -81.66;
  s.lat_deg = 30.32;
  s.meridian_convergence_deg = 0.4;
  s.window_centre = *ParseUtcTime("2015-06-01T16:00:00Z");
  return s;
}

SamplerOptions Options(AzimuthSampling a) {
  SamplerOptions o;
  o.azimuth = a;
  o.image_size = 64;
  return o;
}

bool SameCamera(const splat::AffineCamera& a, const splat::AffineCamera& b) {
  return a.W == b.W && a.b == b.b && a.width == b.width && a.height == b.height;
}

TEST(PseudoViewSampler, TargetsOnTheThreeByThreeNdcGrid) {
  for (AzimuthSampling a : {AzimuthSampling::kStepped, AzimuthSampling::kRandom}) {
    const auto views = SamplePseudoViews(Options(a), Site(), 7, 0, 90);
    std::set<std::pair<double, double>> cells;
    for (const auto& v : views) {
      for (double t : {v.target_ndc.x(), v.target_ndc.y()}) {
        EXPECT_TRUE(t == -kTargetGridNdc || t == 0.0 || t == kTargetGridNdc) << t;
      }
      cells.insert({v.target_ndc.x(), v.target_ndc.y()});
      // NDC spans the tile box: the target is the box centre plus NDC times the half extent.
      EXPECT_NEAR(v.target_tile.x(), 10.0 + 64.0 * v.target_ndc.x(), 1e-12);
      EXPECT_NEAR(v.target_tile.y(), -6.0 + 64.0 * v.target_ndc.y(), 1e-12);
      EXPECT_EQ(v.target_tile.z(), 3.0);
      // The target lands in the middle of the image.
      const Eigen::Vector2d px = v.camera.Project(v.target_tile);
      EXPECT_NEAR(px.x(), 31.5, 1e-9);
      EXPECT_NEAR(px.y(), 31.5, 1e-9);
    }
    EXPECT_EQ(cells.size(), 9u) << ToString(a);
  }
  // Stepped: nine views, one per cell.
  const auto nine = SamplePseudoViews(Options(AzimuthSampling::kStepped), Site(), 7, 0, 9);
  std::set<std::pair<double, double>> cells;
  for (const auto& v : nine) cells.insert({v.target_ndc.x(), v.target_ndc.y()});
  EXPECT_EQ(cells.size(), 9u);
}

TEST(PseudoViewSampler, AnglesAndZoomInThePapersRanges) {
  for (AzimuthSampling a : {AzimuthSampling::kStepped, AzimuthSampling::kRandom}) {
    for (const auto& v : SamplePseudoViews(Options(a), Site(), 3, 1, 180)) {
      EXPECT_GE(v.elevation_deg, kElevationMinDeg);
      EXPECT_LE(v.elevation_deg, kElevationMaxDeg);
      EXPECT_GE(v.zoom, kZoomMin);
      EXPECT_LE(v.zoom, kZoomMax);
      EXPECT_GE(v.azimuth_deg, kAzimuthMinDeg);
      EXPECT_LE(v.azimuth_deg, kAzimuthMaxDeg);
      EXPECT_EQ(v.camera.width, 64);
      EXPECT_EQ(v.camera.height, 64);
      // Scale: zoom times 1 / GSD pixels per metre.
      EXPECT_NEAR(v.camera.W.row(0).norm(), v.zoom / 0.5, 1e-9);
    }
  }
}

TEST(PseudoViewSampler, SunsAtLeastFortyFiveDegreesHighInTheTenYearWindow) {
  const SceneSite site = Site();
  const double centre = site.window_centre.PosixSeconds();
  int resampled = 0;
  for (const auto& v : SamplePseudoViews(Options(AzimuthSampling::kRandom), site, 11, 0, 120)) {
    EXPECT_GE(v.sun.elevation_deg, kSunMinElevationDeg);
    EXPECT_LE(v.sun.elevation_deg, 90.0);
    EXPECT_LE(std::abs(v.sun_time.PosixSeconds() - centre), 5.0 * kSecondsPerYear + 1.0) << v.sun_time.Iso8601();
    // The recorded sun is ERFA's at the recorded time and the tile centre.
    const geo::SolarPosition p = geo::ComputeSolarPosition(v.sun_time, site.lon_deg, site.lat_deg);
    EXPECT_NEAR(p.elevation_deg, v.sun.elevation_deg, 1e-3);
    EXPECT_NEAR(p.azimuth_deg, v.sun.azimuth_deg, 1e-3);
    // In the tile frame the azimuth is from grid north.
    const Eigen::Vector3d d =
        geo::SunDirection(v.sun.azimuth_deg - site.meridian_convergence_deg, v.sun.elevation_deg);
    EXPECT_LT((d - v.sun_dir_in_tile).norm(), 1e-9);
    resampled += v.sun_draws > 1 ? 1 : 0;
  }
  // At 30 deg N most instants (night, winter, morning) are rejected: the resampling is exercised.
  EXPECT_GT(resampled, 60);
}

TEST(PseudoViewSampler, TheWindowIsCentredOnTheAcquisitionDate) {
  const UtcTime centre = *ParseUtcTime("2015-06-01T16:00:00Z");
  double lo = 1e300, hi = -1e300;
  for (int i = 0; i < 300; ++i) {
    const SunSample s = SampleSun(centre, kSunWindowYears, -81.66, 30.32, kSunMinElevationDeg, std::uint64_t(i));
    lo = std::min(lo, s.time.PosixSeconds() - centre.PosixSeconds());
    hi = std::max(hi, s.time.PosixSeconds() - centre.PosixSeconds());
  }
  // Both halves of the window are reached, and nothing beyond it.
  EXPECT_LT(lo, -4.0 * kSecondsPerYear);
  EXPECT_GT(hi, 4.0 * kSecondsPerYear);
  EXPECT_GE(lo, -5.0 * kSecondsPerYear);
  EXPECT_LE(hi, 5.0 * kSecondsPerYear);
}

TEST(PseudoViewSampler, ASiteWhereTheSunNeverRisesHighEnoughIsAnError) {
  // At 80 deg N the noon sun stays below 34 deg all year.
  const UtcTime centre = *ParseUtcTime("2015-06-01T12:00:00Z");
  EXPECT_THROW(SampleSun(centre, kSunWindowYears, 15.0, 80.0, kSunMinElevationDeg, 1), Error);
}

TEST(PseudoViewSampler, ReproduciblePerSeedCycleAndView) {
  for (AzimuthSampling a : {AzimuthSampling::kStepped, AzimuthSampling::kRandom}) {
    const SamplerOptions o = Options(a);
    const auto all = SamplePseudoViews(o, Site(), 5, 2, 20);
    ASSERT_EQ(all.size(), 20u);
    for (int i = 0; i < 20; ++i) {
      EXPECT_EQ(all[std::size_t(i)].index, i);
      EXPECT_EQ(all[std::size_t(i)].cycle, 2);
      // A view alone is the view of the whole cycle: it depends on (seed, cycle, view) only.
      const PseudoViewSpec v = SamplePseudoView(o, Site(), 5, 2, i, 20);
      EXPECT_TRUE(SameCamera(v.camera, all[std::size_t(i)].camera));
      EXPECT_EQ(v.sun_time.PosixSeconds(), all[std::size_t(i)].sun_time.PosixSeconds());
    }
    // Another seed, cycle or view draws another camera and sun.
    const PseudoViewSpec v = SamplePseudoView(o, Site(), 5, 2, 3, 20);
    for (const PseudoViewSpec& w :
         {SamplePseudoView(o, Site(), 6, 2, 3, 20), SamplePseudoView(o, Site(), 5, 3, 3, 20),
          SamplePseudoView(o, Site(), 5, 2, 4, 20)}) {
      EXPECT_FALSE(SameCamera(v.camera, w.camera));
      EXPECT_NE(v.sun_time.PosixSeconds(), w.sun_time.PosixSeconds());
    }
  }
  EXPECT_NE(ViewSeed(1, 0, 1), ViewSeed(1, 1, 0));
  EXPECT_EQ(ViewSeed(1, 2, 3), ViewSeed(1, 2, 3));
}

TEST(PseudoViewSampler, CountsAsAsked) {
  EXPECT_EQ(SamplePseudoViews(Options(AzimuthSampling::kStepped), Site(), 1, 0, 180).size(), 180u);
  EXPECT_EQ(SamplePseudoViews(Options(AzimuthSampling::kRandom), Site(), 1, 0, 1).size(), 1u);
  EXPECT_THROW(SamplePseudoView(Options(AzimuthSampling::kRandom), Site(), 1, 0, 5, 5), Error);
}

TEST(PseudoViewSampler, SteppedAzimuthsCoverTheCircleInFixedIncrementsRandomOnesDoNot) {
  const int n = 36;
  const auto stepped = SamplePseudoViews(Options(AzimuthSampling::kStepped), Site(), 9, 0, n);
  for (int i = 1; i < n; ++i) {
    EXPECT_NEAR(stepped[std::size_t(i)].azimuth_deg - stepped[std::size_t(i - 1)].azimuth_deg, 360.0 / n, 1e-9);
  }
  EXPECT_LT(stepped.front().azimuth_deg, -180.0 + 360.0 / n + 1e-9);
  // Another cycle turns the steps by its own offset.
  const auto next = SamplePseudoViews(Options(AzimuthSampling::kStepped), Site(), 9, 1, n);
  EXPECT_NE(next.front().azimuth_deg, stepped.front().azimuth_deg);
  // Random azimuths: the gaps between sorted draws are uneven.
  const auto random = SamplePseudoViews(Options(AzimuthSampling::kRandom), Site(), 9, 0, n);
  std::vector<double> az;
  for (const auto& v : random) az.push_back(v.azimuth_deg);
  std::sort(az.begin(), az.end());
  double max_gap = 0;
  for (std::size_t i = 1; i < az.size(); ++i) max_gap = std::max(max_gap, az[i] - az[i - 1]);
  EXPECT_GT(max_gap, 1.5 * 360.0 / n);
}

TEST(PseudoViewSampler, NamesOfTheAzimuthForms) {
  EXPECT_EQ(ParseAzimuthSampling("stepped"), AzimuthSampling::kStepped);
  EXPECT_EQ(ParseAzimuthSampling("random"), AzimuthSampling::kRandom);
  EXPECT_THROW(ParseAzimuthSampling("zigzag"), Error);
  EXPECT_EQ(ToString(SamplerOptions{}.azimuth), "stepped");  // the default (sampler.h says why)
}

}  // namespace
}  // namespace satsplat::refine
