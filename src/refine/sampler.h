#pragma once
// The pseudo-view sampler of the refine stage (paper sections "Novel View Sampling" and "Implementation";
// docs/architecture.md, "The refine stage"): per pseudo view one novel affine camera (eq. generate_camera:
// target t on the 3 x 3 NDC grid {-0.25, 0, 0.25}^2 of the scene, azimuth, elevation, zoom) and one sun (a
// timestamp uniform in a ten-year window centred on the acquisition date, the solar position at the tile
// centre through ERFA, resampled until the sun is at least 45 deg high). Every view is drawn from its own
// generator seeded by (seed, cycle, view), so a view is the same whatever was drawn before it, and a resumed
// cycle samples the views it had.
//
// Two forms of the azimuth (the paper gives both): "Novel View Sampling" draws phi ~ U(0, 360) deg (kRandom);
// "Implementation" samples it "from [-180, 180] with fixed increments to cover the entire visibility
// hemisphere" (kStepped: view i of N at -180 + 360 (i + o) / N, o a per-cycle offset in [0, 1) so that cycles
// see different azimuths; the target cell is i mod 9, so that each cell gets N / 9 azimuths around the circle).
// kStepped is the default: it is what the paper's experiments ran (the Implementation section describes them),
// and with few views (the demo's, a test's) it covers the circle and every target cell evenly where random
// draws may cluster. Elevation and zoom are uniform draws in both forms (the paper's "sampled from").

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "geo/sun.h"
#include "splat/camera.h"
#include "util/time.h"

namespace satsplat::refine {

// Targets on {-kTargetGridNdc, 0, kTargetGridNdc}^2 in the scene's NDC (paper, Implementation: the 3 x 3 grid
// {-0.25, 0.0, 0.25}^2). NDC spans the tile box, -1 to 1 across it: 0.25 NDC is a quarter of the half side.
inline constexpr double kTargetGridNdc = 0.25;
inline constexpr int kTargetCells = 9;  // the 3 x 3 grid
// Zoom s ~ U(4, 6) (paper, Implementation).
inline constexpr double kZoomMin = 4.0;
inline constexpr double kZoomMax = 6.0;
// Camera elevation theta ~ U(5, 86) deg (paper, Implementation).
inline constexpr double kElevationMinDeg = 5.0;
inline constexpr double kElevationMaxDeg = 86.0;
// Azimuth range (paper, Implementation: [-180, 180] deg; "Novel View Sampling": U(0, 360), the same circle).
inline constexpr double kAzimuthMinDeg = -180.0;
inline constexpr double kAzimuthMaxDeg = 180.0;
// Pseudo view size, pixels (paper, Implementation: 1024 x 1024).
inline constexpr int kPseudoViewPx = 1024;
// The sun: elevation constrained to [45, 90] deg, resampling the timestamp until it is (paper, "Novel View
// Sampling").
inline constexpr double kSunMinElevationDeg = 45.0;
// The timestamp window, years, centred on the acquisition date (paper: "ten-year window centered on the
// acquisition date"; Implementation: 2014-2024 for the 2014-2016 WorldView-3 acquisitions of DFC2019).
inline constexpr double kSunWindowYears = 10.0;
// Mean Gregorian year, seconds (the window's length).
inline constexpr double kSecondsPerYear = 365.2425 * 86400.0;
// Draws of the timestamp before the sun sampler gives up (a site where the sun never reaches the minimum
// elevation, e.g. beyond the polar circles for 45 deg). At 30 deg N about a quarter of all instants qualify,
// so 10,000 draws fail with probability below 1e-1000.
inline constexpr int kMaxSunDraws = 10000;

enum class AzimuthSampling { kStepped, kRandom };
// "stepped" or "random"; Error otherwise.
AzimuthSampling ParseAzimuthSampling(const std::string& name);
std::string ToString(AzimuthSampling s);

struct SamplerOptions {
  double target_grid = kTargetGridNdc;  // NDC
  double zoom_min = kZoomMin, zoom_max = kZoomMax;
  double elevation_min_deg = kElevationMinDeg, elevation_max_deg = kElevationMaxDeg;
  AzimuthSampling azimuth = AzimuthSampling::kStepped;
  int image_size = kPseudoViewPx;  // pixels, square
  double sun_min_elevation_deg = kSunMinElevationDeg;
  double sun_window_years = kSunWindowYears;
  void Check() const;  // OptionError naming the field (util/options.h)
};

// Where the views are taken: the tile box and the site.
struct SceneSite {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();  // tile box centre, tile frame (m)
  double half_extent_m = 1.0;                        // half the longer side of the tile box (NDC unit)
  double target_altitude_m = 0.0;                    // altitude of the targets, tile frame
  double source_gsd_m = 0.5;                         // the scene scale sigma = 1 / GSD pixels per metre
  double lon_deg = 0, lat_deg = 0;                   // tile centre, for the solar position
  // Grid north minus true north at the tile centre (geo::TileFrame::MeridianConvergenceDeg): a solar azimuth
  // from true north becomes azimuth - convergence in the tile frame, as the views stage does.
  double meridian_convergence_deg = 0;
  UtcTime window_centre;  // the acquisition date the sun window is centred on
};

struct PseudoViewSpec {
  int cycle = 0, index = 0;
  Eigen::Vector2d target_ndc = Eigen::Vector2d::Zero();
  Eigen::Vector3d target_tile = Eigen::Vector3d::Zero();
  double azimuth_deg = 0, elevation_deg = 0, zoom = 1;
  splat::AffineCamera camera;
  UtcTime sun_time;
  geo::SolarPosition sun;                                      // from true north, as ERFA gives it
  Eigen::Vector3d sun_dir_in_tile = Eigen::Vector3d::UnitZ();  // towards the sun, tile (grid) frame
  int sun_draws = 1;                                           // timestamps drawn until the sun was high enough
};

// The seed of view `view` of cycle `cycle`: a SplitMix64 mix of the three, so nearby triples give unrelated
// generators.
std::uint64_t ViewSeed(std::uint64_t seed, int cycle, int view);

// View `view` of `count` of cycle `cycle`. Throws Error when no timestamp of the window puts the sun high enough
// within kMaxSunDraws draws.
PseudoViewSpec SamplePseudoView(const SamplerOptions& options, const SceneSite& site, std::uint64_t seed,
                                int cycle, int view, int count);
// Views 0 .. count - 1 of the cycle.
std::vector<PseudoViewSpec> SamplePseudoViews(const SamplerOptions& options, const SceneSite& site,
                                              std::uint64_t seed, int cycle, int count);

// The sun of one draw sequence: timestamps uniform in [centre - years / 2, centre + years / 2], resampled until
// the elevation at (lon, lat) is >= min_elevation_deg, from a generator seeded by `seed`. Throws Error after
// kMaxSunDraws draws.
struct SunSample {
  UtcTime time;
  geo::SolarPosition position;
  int draws = 1;
};
SunSample SampleSun(const UtcTime& centre, double window_years, double lon_deg, double lat_deg,
                    double min_elevation_deg, std::uint64_t seed);

}  // namespace satsplat::refine
