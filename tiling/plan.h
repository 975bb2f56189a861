#pragma once
// The plan of a tiled run (docs/architecture.md, "Distribution: plan, run, mosaic (tiling, cluster, mosaic)"): the
// area of interest (AOI) cut into overlapping square tiles in one UTM zone, each with the images that see all of
// it and each image's affine residual over it. The coordinator (`satsplat run`) reads the plan; the mosaic assigns
// every pixel and every Gaussian to the tile whose centre is nearest (the perpendicular bisectors of the tile
// centres).
//
// Grid: the AOI is snapped outwards to multiples of the plan's grid step (the DSM export's cell size), then cut
// into n_x x n_y cores of (almost) equal size: n = ceil(AOI width / tile size), cores differ by at most one
// cell, so the nearest-centre cell of every pixel is its core and the overlap always covers it. A tile's
// extent is its core grown by overlap / 2 on each side (neighbours share a band `overlap` wide), clipped to the
// AOI. Plan file: docs/formats.md ("Plan").

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "geo/utm_box.h"
#include "io/dataset.h"

namespace satsplat::tiling {

// Defaults: 256 m tiles, 32 m overlap (docs/regional-run.md, "2. Plan").
inline constexpr double kDefaultTileSizeM = 256.0;
inline constexpr double kDefaultOverlapM = 32.0;
// Tile edges lie on multiples of this step: the DSM export's default cell (export.dsm_gsd_m, 0.5 m), so that
// tile DSMs share one grid and the mosaic only copies cells.
inline constexpr double kDefaultGridStepM = 0.5;
// A tile needs at least as many images as the tile job does.
inline constexpr int kDefaultMinImages = 2;
// The affine camera must stay sub-pixel over a tile (docs/architecture.md, "Distribution: plan, run, mosaic
// (tiling, cluster, mosaic)"; the paper's affine approximation): an image whose largest residual over the tile box
// exceeds this flags the tile.
inline constexpr double kDefaultMaxAffineResidualPx = 0.5;
// Without a DSM or --heights, heights are taken from the images' metadata (min_alt / max_alt) or, failing
// that, the RPC's height offset +- photogrammetry::kDefaultHeightHalfRangeM (photogrammetry/coverage.h).
// Height margin around a DSM's range, as the tile job's affine fits (jobs/tile_job.cc kAltitudeMarginM).
inline constexpr double kDsmHeightMarginM = 5.0;
// Version of the plan file (`format` "satsplat-plan"); readers accept exactly this version.
inline constexpr int kPlanFormatVersion = 1;

// Tile extents, cores and the AOI are geo::UtmBox (geo/utm_box.h), the type the tile job takes too.
using geo::UtmBox;

struct TileImage {
  std::string name;
  double affine_rms_px = 0, affine_max_px = 0;
};

struct Tile {
  std::string id;  // "r<row>_c<col>", rows from the north
  int row = 0, col = 0;
  UtmBox core, extent;
  double centre_e = 0, centre_n = 0;  // centre of the core: the bisector mosaic's generator
  std::vector<TileImage> images;      // the images that see the whole extent at every planned height
  std::vector<std::string> flags;     // why the tile cannot run (too few images, residual too large)
  bool Runnable() const { return flags.empty(); }
};

struct Plan {
  std::filesystem::path dataset;  // absolute
  int epsg = 0;                   // UTM zone of every tile (326zz / 327zz)
  UtmBox aoi;                     // snapped to the grid
  double grid_step_m = kDefaultGridStepM, tile_size_m = kDefaultTileSizeM, overlap_m = kDefaultOverlapM;
  double h_min = 0, h_max = 0;  // ellipsoidal heights of the coverage and residual checks
  int min_images = kDefaultMinImages;
  double max_affine_residual_px = kDefaultMaxAffineResidualPx;
  int rows = 0, cols = 0;
  std::vector<Tile> tiles;  // row-major from the north-west

  const Tile& Find(const std::string& id) const;
};

struct PlanOptions {
  double tile_size_m = kDefaultTileSizeM;
  double overlap_m = kDefaultOverlapM;
  double grid_step_m = kDefaultGridStepM;
  int min_images = kDefaultMinImages;
  double max_affine_residual_px = kDefaultMaxAffineResidualPx;
  // Default: the DSM's extent, else the largest area on the grid that min_images images see at every planned
  // height (photogrammetry::CommonCoverage).
  std::optional<UtmBox> aoi;
  std::optional<std::pair<double, double>> heights;  // default: the DSM's range, else the metadata's
  std::filesystem::path dsm;                         // optional initial DSM: AOI, heights and zone
  std::optional<int> epsg;  // default: the DSM's zone, else the zone of the images' centre

  // Throws satsplat::Error naming the option for a non-positive tile size or grid step, an overlap outside
  // [0, tile size), a min_images below 1 or a non-positive residual.
  void Check() const;
};

// Plans the run. Throws FileError / Error when the dataset has no images, the AOI is empty or lies outside the
// images, or the DSM is not a UTM GeoTIFF.
Plan MakePlan(const io::Dataset& dataset, const PlanOptions& options);

// The plan file (JSON); writing is atomic. ReadPlan throws FileError naming the file and the field for a file
// that is not a plan, of another version, or inconsistent (overlapping ids, a tile outside the AOI, ...).
void WritePlan(const std::filesystem::path& path, const Plan& plan);
Plan ReadPlan(const std::filesystem::path& path);

}  // namespace satsplat::tiling
