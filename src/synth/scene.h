#pragma once
// Procedural urban scenes with exact ground truth: gentle terrain, buildings of 3-60 m (flat and gabled roofs,
// L-shapes, courtyards), trees with rounded canopies, a road grid with markings, a water patch. Everything is a
// 2.5D heightfield of fine cells (a third of the truth DSM's GSD, so each truth pixel centre is a cell centre)
// with an albedo and a LAS class per cell.

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "synth/heightfield.h"

namespace satsplat::synth {

struct ScenePreset {
  std::string name;
  double aoi_m = 64;     // side of the square area of interest (the truth DSM's extent)
  double margin_m = 16;  // scene beyond the AOI: buildings there cast shadows and fill oblique views
  int num_images = 12;
  double gsd_min_m = 0.3, gsd_max_m = 0.5;               // issue: GSD 0.3-0.5 m
  double off_nadir_min_deg = 5, off_nadir_max_deg = 35;  // issue: off-nadir 5-35 deg
  int samples_per_axis = 2;                              // supersampling of each pixel (box filter), n x n rays
  double cars_per_hectare = 25;
};

// tiny (tests: 64 m, 12 images near 128 px), small (demo: 128 m, 16 images of 256-384 px), jax-like (a
// DFC2019 tile: 256 m, 20 images of 512-1024 px). Throws Error for another name.
ScenePreset PresetByName(const std::string& name);

// Truth DSM sampling of every preset (DFC2019 truth DSMs are 0.5 m).
inline constexpr double kTruthGsdM = 0.5;
// Fine cells per truth pixel side (odd, so truth pixel centres are cell centres).
inline constexpr int kCellsPerTruthPixel = 3;
// Ground ellipsoidal height around Jacksonville (geoid about -28 m): the terrain undulates around it.
inline constexpr double kBaseGroundHeightM = -26.0;

enum class SurfaceKind : std::uint8_t { kGround, kRoad, kMarking, kRoof, kTree, kWater };

struct Building {
  Eigen::Vector3f wall_albedo;
  float base_height = 0;  // ground level at its foot
  float top_height = 0;   // eave (flat roof) height
};

struct Scene {
  ScenePreset preset;
  std::uint64_t seed = 0;
  Heightfield height;
  std::vector<Eigen::Vector3f> albedo;  // per cell
  std::vector<std::uint8_t> las_class;  // per cell: 2 ground, 5 tree, 6 building, 9 water
  std::vector<SurfaceKind> kind;        // per cell
  std::vector<std::int32_t> building;   // per cell: index into buildings, or -1
  std::vector<Building> buildings;

  Scene(const ScenePreset& p, std::uint64_t s, Heightfield h) : preset(p), seed(s), height(std::move(h)) {}
  double half_aoi() const { return preset.aoi_m / 2; }
};

Scene GenerateScene(const ScenePreset& preset, std::uint64_t seed);

// Deterministic hash noise in [0, 1) of integer coordinates and a seed.
float HashNoise(std::uint64_t seed, std::int64_t a, std::int64_t b, std::int64_t c = 0);

}  // namespace satsplat::synth
