#include "synth/scene.h"

#include <algorithm>
#include <cmath>

#include "util/error.h"
#include "util/rng.h"

namespace satsplat::synth {
namespace {

using Vec3f = Eigen::Vector3f;

double Terrain(double x, double y, const double (&ph)[3]) {
  // Gentle undulation of a few metres over hundreds of metres (Jacksonville is flat).
  return kBaseGroundHeightM + 1.2 * std::sin(x / 95.0 + ph[0]) + 0.8 * std::cos(y / 70.0 + ph[1]) +
         0.5 * std::sin((x + y) / 45.0 + ph[2]);
}

struct Rect {
  double x0, y0, x1, y1;
  bool Contains(double x, double y) const { return x >= x0 && x < x1 && y >= y0 && y < y1; }
};

}  // namespace

float HashNoise(std::uint64_t seed, std::int64_t a, std::int64_t b, std::int64_t c) {
  std::uint64_t h = seed * 0x9E3779B97F4A7C15ull;
  for (std::uint64_t v : {std::uint64_t(a), std::uint64_t(b), std::uint64_t(c)}) {
    h ^= v + 0x9E3779B97F4A7C15ull + (h << 6) + (h >> 2);
    h ^= h >> 33;
    h *= 0xFF51AFD7ED558CCDull;
    h ^= h >> 33;
  }
  return float(h >> 40) / float(1ull << 24);
}

ScenePreset PresetByName(const std::string& name) {
  ScenePreset p;
  p.name = name;
  if (name == "tiny") {
    p.aoi_m = 64, p.margin_m = 16, p.num_images = 12, p.gsd_min_m = 0.45, p.gsd_max_m = 0.5;
    p.samples_per_axis = 2;
  } else if (name == "small") {
    p.aoi_m = 128, p.margin_m = 20, p.num_images = 16, p.gsd_min_m = 0.35, p.gsd_max_m = 0.5;
    p.samples_per_axis = 2;
  } else if (name == "jax-like") {
    p.aoi_m = 256, p.margin_m = 24, p.num_images = 20, p.gsd_min_m = 0.3, p.gsd_max_m = 0.5;
    p.samples_per_axis = 1;
  } else {
    Fail("unknown preset '{}' (expected tiny, small or jax-like)", name);
  }
  return p;
}

Scene GenerateScene(const ScenePreset& preset, std::uint64_t seed) {
  Rng rng(seed);
  const double cell = kTruthGsdM / kCellsPerTruthPixel;
  const double margin = std::round(preset.margin_m / kTruthGsdM) * kTruthGsdM;
  const double half = preset.aoi_m / 2 + margin;
  const int n = static_cast<int>(std::lround(2 * half / cell));
  const double ph[3] = {rng.Uniform(0, 6.28), rng.Uniform(0, 6.28), rng.Uniform(0, 6.28)};
  Scene s(preset, seed, Heightfield(n, n, -half, -half, cell, 0.0f, float(Terrain(0, 0, ph))));
  const std::size_t cells = std::size_t(n) * n;
  s.albedo.assign(cells, Vec3f(0.22f, 0.30f, 0.15f));
  s.las_class.assign(cells, 2);
  s.kind.assign(cells, SurfaceKind::kGround);
  s.building.assign(cells, -1);
  auto centre = [&](int i) { return -half + (i + 0.5) * cell; };
  auto idx = [&](int ix, int iy) { return std::size_t(iy) * n + ix; };
  auto cell_range = [&](double lo, double hi) {
    return std::pair<int, int>{std::max(0, int(std::floor((lo + half) / cell))),
                               std::min(n - 1, int(std::ceil((hi + half) / cell)))};
  };

  // Terrain, ground albedo with grass/soil patches and fine texture.
  for (int iy = 0; iy < n; ++iy) {
    for (int ix = 0; ix < n; ++ix) {
      const double x = centre(ix), y = centre(iy);
      s.height.at(ix, iy) = float(Terrain(x, y, ph));
      const float patch = HashNoise(seed, int(std::floor(x / 6)), int(std::floor(y / 6)), 1);
      const float fine = HashNoise(seed, ix, iy, 2) - 0.5f;
      const Vec3f grass(0.20f, 0.30f, 0.13f), soil(0.36f, 0.31f, 0.24f);
      s.albedo[idx(ix, iy)] = (patch < 0.3f ? soil : grass) * (1.0f + 0.25f * fine);
    }
  }

  // Road grid with lane markings: dashed centre lines.
  const double spacing = rng.Uniform(38, 54), road_w = rng.Uniform(7, 9);
  const double off_x = rng.Uniform(0, spacing), off_y = rng.Uniform(0, spacing);
  auto road_coord = [&](double v, double off) {  // signed distance to the nearest road centre line
    const double k = std::round((v - off) / spacing);
    return v - (off + k * spacing);
  };
  for (int iy = 0; iy < n; ++iy) {
    for (int ix = 0; ix < n; ++ix) {
      const double x = centre(ix), y = centre(iy);
      const double dx = road_coord(x, off_x), dy = road_coord(y, off_y);
      const bool on_x = std::abs(dx) < road_w / 2, on_y = std::abs(dy) < road_w / 2;
      if (!on_x && !on_y) continue;
      const std::size_t c = idx(ix, iy);
      s.kind[c] = SurfaceKind::kRoad;
      s.albedo[c] = Vec3f(0.13f, 0.13f, 0.14f) * (1.0f + 0.3f * (HashNoise(seed, ix, iy, 3) - 0.5f));
      const bool crossing = on_x && on_y;
      const bool dash_y = std::fmod(std::abs(y), 6.0) < 3.0, dash_x = std::fmod(std::abs(x), 6.0) < 3.0;
      if (!crossing && ((on_x && std::abs(dx) < 0.12 && dash_y) || (on_y && std::abs(dy) < 0.12 && dash_x))) {
        s.kind[c] = SurfaceKind::kMarking;
        s.albedo[c] = Vec3f(0.78f, 0.77f, 0.70f);
      }
    }
  }
  auto is_free = [&](const Rect& r) {
    const auto [x0, x1] = cell_range(r.x0, r.x1);
    const auto [y0, y1] = cell_range(r.y0, r.y1);
    for (int iy = y0; iy <= y1; ++iy)
      for (int ix = x0; ix <= x1; ++ix)
        if (s.kind[idx(ix, iy)] != SurfaceKind::kGround) return false;
    return true;
  };

  // Water patch: one ellipse in a free spot.
  for (int attempt = 0; attempt < 50; ++attempt) {
    const double cx = rng.Uniform(-half + 10, half - 10), cy = rng.Uniform(-half + 10, half - 10);
    const double ax = rng.Uniform(5, 9), ay = rng.Uniform(4, 7);
    if (!is_free({cx - ax, cy - ay, cx + ax, cy + ay})) continue;
    const float level = float(Terrain(cx, cy, ph) - 0.8);
    const auto [x0, x1] = cell_range(cx - ax, cx + ax);
    const auto [y0, y1] = cell_range(cy - ay, cy + ay);
    for (int iy = y0; iy <= y1; ++iy) {
      for (int ix = x0; ix <= x1; ++ix) {
        const double u = (centre(ix) - cx) / ax, v = (centre(iy) - cy) / ay;
        if (u * u + v * v > 1) continue;
        const std::size_t c = idx(ix, iy);
        s.kind[c] = SurfaceKind::kWater;
        s.las_class[c] = 9;
        s.height.at(ix, iy) = level;
        s.albedo[c] = Vec3f(0.05f, 0.09f, 0.12f) * (1.0f + 0.1f * (HashNoise(seed, ix, iy, 4) - 0.5f));
      }
    }
    break;
  }

  // Buildings: a few per block, inset from the roads.
  const Vec3f roof_palette[] = {{0.55f, 0.55f, 0.53f},
                                {0.28f, 0.28f, 0.30f},
                                {0.48f, 0.28f, 0.22f},
                                {0.80f, 0.80f, 0.78f},
                                {0.40f, 0.45f, 0.42f}};
  const Vec3f wall_palette[] = {{0.60f, 0.57f, 0.50f}, {0.45f, 0.42f, 0.40f}, {0.70f, 0.66f, 0.60f}};
  const int k_lo = int(std::floor((-half - off_x) / spacing)) - 1, k_hi = int(std::ceil((half - off_x) / spacing));
  const int l_lo = int(std::floor((-half - off_y) / spacing)) - 1, l_hi = int(std::ceil((half - off_y) / spacing));
  for (int k = k_lo; k <= k_hi; ++k) {
    for (int l = l_lo; l <= l_hi; ++l) {
      const double bx0 = off_x + k * spacing + road_w / 2 + 2.5,
                   bx1 = off_x + (k + 1) * spacing - road_w / 2 - 2.5;
      const double by0 = off_y + l * spacing + road_w / 2 + 2.5,
                   by1 = off_y + (l + 1) * spacing - road_w / 2 - 2.5;
      const int count = int(rng.Integer(1, 3));
      for (int b = 0; b < count; ++b) {
        const double w = rng.Uniform(8, std::max(9.0, (bx1 - bx0) * 0.9));
        const double d = rng.Uniform(8, std::max(9.0, (by1 - by0) * (count > 1 ? 0.45 : 0.9)));
        const double x0 = rng.Uniform(bx0, std::max(bx0, bx1 - w)), y0 = rng.Uniform(by0, std::max(by0, by1 - d));
        const Rect r{x0, y0, std::min(x0 + w, bx1), std::min(y0 + d, by1)};
        if (r.x1 - r.x0 < 5 || r.y1 - r.y0 < 5 || !is_free(r)) continue;
        const double u = rng.Uniform(0, 1);
        const double height = 3.0 + 57.0 * u * u * u;  // issue: 3-60 m, mostly low
        const double type = rng.Uniform(0, 1);
        const bool gabled = height < 15 && type < 0.35;
        const bool l_shape = !gabled && type >= 0.35 && type < 0.55;
        const bool courtyard =
            !gabled && !l_shape && type >= 0.55 && type < 0.7 && (r.x1 - r.x0) > 16 && (r.y1 - r.y0) > 16;
        const Rect notch{r.x0 + (r.x1 - r.x0) * 0.5, r.y0 + (r.y1 - r.y0) * 0.5, r.x1, r.y1};  // removed for L
        const Rect court{r.x0 + 5, r.y0 + 5, r.x1 - 5, r.y1 - 5};
        Building bld;
        bld.base_height = float(Terrain(0.5 * (r.x0 + r.x1), 0.5 * (r.y0 + r.y1), ph));
        bld.top_height = float(bld.base_height + height);
        bld.wall_albedo = wall_palette[rng.Integer(0, 2)];
        const int id = int(s.buildings.size());
        s.buildings.push_back(bld);
        const Vec3f roof = roof_palette[rng.Integer(0, 4)];
        const bool ridge_along_x = (r.x1 - r.x0) >= (r.y1 - r.y0);
        const double half_span = ridge_along_x ? (r.y1 - r.y0) / 2 : (r.x1 - r.x0) / 2;
        const double rise = 0.35 * half_span;
        const auto [cx0, cx1] = cell_range(r.x0, r.x1);
        const auto [cy0, cy1] = cell_range(r.y0, r.y1);
        for (int iy = cy0; iy <= cy1; ++iy) {
          for (int ix = cx0; ix <= cx1; ++ix) {
            const double x = centre(ix), y = centre(iy);
            if (!r.Contains(x, y) || (l_shape && notch.Contains(x, y)) || (courtyard && court.Contains(x, y))) {
              continue;
            }
            const std::size_t c = idx(ix, iy);
            double top = bld.top_height;
            float shade = 1.0f;
            if (gabled) {
              const double dist =
                  ridge_along_x ? std::abs(y - 0.5 * (r.y0 + r.y1)) : std::abs(x - 0.5 * (r.x0 + r.x1));
              top += rise * (1.0 - dist / half_span);
              const bool side = ridge_along_x ? y > 0.5 * (r.y0 + r.y1) : x > 0.5 * (r.x0 + r.x1);
              shade = side ? 1.08f : 0.92f;
            } else {
              // Flat roofs: a parapet rim and a grid of rooftop units.
              const double rim = std::min({x - r.x0, r.x1 - x, y - r.y0, r.y1 - y});
              const bool unit = std::fmod(x - r.x0, 7.0) < 2.0 && std::fmod(y - r.y0, 9.0) < 2.5 && rim > 2.0;
              if (rim < 0.4) shade = 0.75f;
              if (unit) shade = 1.3f;
            }
            s.height.at(ix, iy) = float(top);
            s.kind[c] = SurfaceKind::kRoof;
            s.las_class[c] = 6;
            s.building[c] = id;
            s.albedo[c] = (roof * shade * (1.0f + 0.12f * (HashNoise(seed, ix, iy, 5) - 0.5f))).cwiseMin(1.0f);
          }
        }
      }
    }
  }

  // Trees: rounded canopies on free ground.
  const int trees = int(std::lround(preset.aoi_m * preset.aoi_m / 160.0));
  for (int t = 0; t < trees; ++t) {
    const double cx = rng.Uniform(-half, half), cy = rng.Uniform(-half, half);
    const double rad = rng.Uniform(2.0, 5.0), h = rng.Uniform(5.0, 13.0);
    if (!is_free({cx - rad, cy - rad, cx + rad, cy + rad})) continue;
    const double ground = Terrain(cx, cy, ph);
    const auto [x0, x1] = cell_range(cx - rad, cx + rad);
    const auto [y0, y1] = cell_range(cy - rad, cy + rad);
    for (int iy = y0; iy <= y1; ++iy) {
      for (int ix = x0; ix <= x1; ++ix) {
        const double q = std::hypot(centre(ix) - cx, centre(iy) - cy) / rad;
        if (q >= 1) continue;
        const std::size_t c = idx(ix, iy);
        const float top = float(ground + h * (0.55 + 0.45 * std::sqrt(1 - q * q)));
        if (top <= s.height.at(ix, iy)) continue;
        s.height.at(ix, iy) = top;
        s.kind[c] = SurfaceKind::kTree;
        s.las_class[c] = 5;
        s.albedo[c] = Vec3f(0.10f, 0.22f, 0.07f) * (0.8f + 0.4f * HashNoise(seed, ix, iy, 6));
      }
    }
  }
  s.height.Finalize();
  return s;
}

}  // namespace satsplat::synth
