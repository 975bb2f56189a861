#include "refine/sampler.h"

#include <cmath>

#include "geo/affine.h"
#include "optim/novel_view_ranges.h"
#include "splat/sun_camera.h"
#include "util/error.h"
#include "util/options.h"
#include "util/rng.h"

namespace satsplat::refine {
namespace {

std::uint64_t SplitMix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// Streams of one view's generators: the camera's and the sun's.
constexpr std::uint64_t kSunStream = 0x5u;
// The view index of a cycle's own draws (the stepped azimuth's offset).
constexpr int kCycleDraws = -1;

}  // namespace

AzimuthSampling ParseAzimuthSampling(const std::string& name) {
  if (name == "stepped") return AzimuthSampling::kStepped;
  if (name == "random") return AzimuthSampling::kRandom;
  Fail("azimuth sampling must be \"stepped\" or \"random\", got \"{}\"", name);
}

std::string ToString(AzimuthSampling s) { return s == AzimuthSampling::kStepped ? "stepped" : "random"; }

void SamplerOptions::Check() const {
  optim::CheckNovelViewRanges(target_grid, zoom_min, zoom_max, elevation_min_deg, elevation_max_deg);
  SATSPLAT_CHECK_OPTION_RANGE(image_size, 16, 8192);
  SATSPLAT_CHECK_OPTION_RANGE(sun_min_elevation_deg, 0.1, 89.0);
  SATSPLAT_CHECK_OPTION_RANGE(sun_window_years, 0.0, 100.0);
}

std::uint64_t ViewSeed(std::uint64_t seed, int cycle, int view) {
  std::uint64_t h = SplitMix64(seed);
  h = SplitMix64(h ^ std::uint64_t(std::int64_t(cycle)));
  return SplitMix64(h ^ std::uint64_t(std::int64_t(view)));
}

SunSample SampleSun(const UtcTime& centre, double window_years, double lon_deg, double lat_deg,
                    double min_elevation_deg, std::uint64_t seed) {
  Rng rng(seed);
  const double t0 = centre.PosixSeconds(), half = 0.5 * window_years * kSecondsPerYear;
  for (int draw = 1; draw <= kMaxSunDraws; ++draw) {
    const double t = half > 0 ? rng.Uniform(t0 - half, t0 + half) : t0;
    const UtcTime utc = UtcTime::FromPosixSeconds(t);
    const geo::SolarPosition p = geo::ComputeSolarPosition(utc, lon_deg, lat_deg);
    if (p.elevation_deg >= min_elevation_deg) return {utc, p, draw};
  }
  Fail("no time in the {}-year window around {} puts the sun {} deg high at lon {}, lat {} ({} draws)",
       window_years, centre.Iso8601(), min_elevation_deg, lon_deg, lat_deg, kMaxSunDraws);
}

PseudoViewSpec SamplePseudoView(const SamplerOptions& o, const SceneSite& site, std::uint64_t seed, int cycle,
                                int view, int count) {
  SATSPLAT_CHECK(count > 0 && view >= 0 && view < count, "view {} of {}", view, count);
  PseudoViewSpec v;
  v.cycle = cycle;
  v.index = view;
  Rng rng(ViewSeed(seed, cycle, view));
  const double grid[3] = {-o.target_grid, 0.0, o.target_grid};
  int cell = 0;
  if (o.azimuth == AzimuthSampling::kStepped) {
    cell = view % kTargetCells;
    Rng cycle_rng(ViewSeed(seed, cycle, kCycleDraws));
    const double offset = cycle_rng.Uniform(0.0, 1.0);
    v.azimuth_deg = kAzimuthMinDeg + (kAzimuthMaxDeg - kAzimuthMinDeg) * (view + offset) / count;
  } else {
    cell = int(rng.Integer(0, kTargetCells - 1));
  }
  v.target_ndc = {grid[cell % 3], grid[cell / 3]};
  v.zoom = rng.Uniform(o.zoom_min, o.zoom_max);
  v.elevation_deg = o.elevation_max_deg > o.elevation_min_deg
                        ? rng.Uniform(o.elevation_min_deg, o.elevation_max_deg)
                        : o.elevation_min_deg;
  if (o.azimuth == AzimuthSampling::kRandom) v.azimuth_deg = rng.Uniform(kAzimuthMinDeg, kAzimuthMaxDeg);
  v.target_tile = {site.centre.x() + v.target_ndc.x() * site.half_extent_m,
                   site.centre.y() + v.target_ndc.y() * site.half_extent_m, site.target_altitude_m};
  v.camera = geo::NovelCamera(v.target_tile, v.azimuth_deg, v.elevation_deg, v.zoom, 1.0 / site.source_gsd_m,
                              o.image_size, o.image_size);
  const SunSample sun = SampleSun(site.window_centre, o.sun_window_years, site.lon_deg, site.lat_deg,
                                  o.sun_min_elevation_deg, ViewSeed(seed, cycle, view) ^ SplitMix64(kSunStream));
  v.sun_time = sun.time;
  v.sun = sun.position;
  v.sun_draws = sun.draws;
  v.sun_dir_in_tile = splat::SunDirectionInTile(sun.position.azimuth_deg - site.meridian_convergence_deg,
                                                sun.position.elevation_deg);
  return v;
}

std::vector<PseudoViewSpec> SamplePseudoViews(const SamplerOptions& options, const SceneSite& site,
                                              std::uint64_t seed, int cycle, int count) {
  std::vector<PseudoViewSpec> out;
  out.reserve(std::size_t(std::max(0, count)));
  for (int i = 0; i < count; ++i) out.push_back(SamplePseudoView(options, site, seed, cycle, i, count));
  return out;
}

}  // namespace satsplat::refine
