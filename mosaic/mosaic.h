#pragma once
// City-scale outputs from tiles (docs/architecture.md, "Distribution: plan, run, mosaic (tiling, cluster,
// mosaic)"): every output pixel and every Gaussian belongs to the tile whose centre is nearest, so tiles meet
// along the perpendicular bisectors of their centres (the Voronoi cells of the centres). DSMs may blend across the
// bisectors in a band; Gaussians are each kept once. Both are written block by block / tile by tile, so a city
// need not fit in memory.

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace satsplat::mosaic {

// Width of the blend band across the bisectors, metres: 0 = each pixel from its nearest tile only.
inline constexpr double kDefaultBlendBandM = 0.0;
// Nodata of mosaic DSMs (as the tile DSMs, DFC2019 and the synth truth).
inline constexpr float kDsmNodata = -9999.0f;
// Largest misalignment of a tile DSM's origin to the mosaic grid, in cells, accepted as on the grid.
inline constexpr double kGridAlignmentCells = 1e-3;

struct MosaicTile {
  std::string id;
  double centre_e = 0, centre_n = 0;  // UTM, the bisectors' generator
  std::filesystem::path dsm;          // tile DSM GeoTIFF (may be empty: no DSM)
  std::filesystem::path model_h5;     // tile model (may be empty: no model)
};

// The mosaic's grid: north-up, square cells of `gsd` metres from the north-west corner (e0, n1).
struct MosaicGrid {
  int epsg = 0;
  double e0 = 0, n1 = 0, gsd = 0.5;
  int width = 0, height = 0;
};

// Nearest tile centres. The DSM mosaic asks among the tiles whose raster covers the pixel; the Gaussian merge
// among all tiles (for plans of `satsplat plan` both give the same tile: every core lies inside its extent).
class BisectorPartition {
 public:
  explicit BisectorPartition(const std::vector<MosaicTile>& tiles);
  // Index of the tile with the nearest centre (ties: the lowest index). A bucket grid of the centres makes
  // this O(1) per query for a plan's regular layout.
  int Nearest(double e, double n) const;
  // Blend weight of a tile at squared distance d2 when the nearest candidate is at d2_min, for a band of width
  // band_m: max(0, 1/2 - (d2 - d2_min) / (2 L band)), L the smallest distance between two centres. Continuous
  // across bisectors (both tiles weigh 1/2 on one), 0 beyond band / 2 from the bisector.
  double BlendWeight(double d2, double d2_min, double band_m) const;
  double Distance2(int tile, double e, double n) const;

 private:
  std::vector<Eigen::Vector2d> centres_;
  double spacing_ = 1.0;
  // Buckets of centre indices, row-major over bucket_w_ x bucket_h_ cells of size bucket_cell_ from
  // (bucket_x0_, bucket_y0_): the smallest centre spacing, or larger where centres crowd (about one per cell).
  std::vector<std::vector<int>> buckets_;
  double bucket_x0_ = 0, bucket_y0_ = 0, bucket_cell_ = 1.0;
  int bucket_w_ = 0, bucket_h_ = 0;
};

struct DsmMosaicOptions {
  double blend_band_m = kDefaultBlendBandM;
  bool cloud_optimized = true;  // COG with overviews; else a tiled GeoTIFF
};

struct DsmMosaicStats {
  int tiles = 0;
  std::int64_t cells = 0, valid_cells = 0;
  double seconds = 0;
};

// Writes the DSM mosaic of the tiles' DSMs on `grid` to `out` (atomically). Each pixel comes from the nearest
// tile (by centre) whose DSM covers it with a valid value; with a blend band, from the weighted mean of the
// covering tiles. Throws FileError naming a tile DSM that is not on the grid (another CRS or cell size, or an
// origin off the grid) or cannot be read.
DsmMosaicStats MosaicDsm(const std::vector<MosaicTile>& tiles, const MosaicGrid& grid,
                         const DsmMosaicOptions& options, const std::filesystem::path& out);

struct GaussianMergeStats {
  int tiles = 0;
  std::int64_t read = 0, kept = 0;
  double seconds = 0;
};

// Merges the tiles' models into one model in the frame `origin_utm_h` of zone `epsg`: a Gaussian of tile t is
// kept when t's centre is the nearest to the Gaussian's centre, so each one appears once. Streams to `h5` and,
// when not empty, `ply` (both atomically). FileError for a model in another zone or with other channels.
GaussianMergeStats MergeGaussians(const std::vector<MosaicTile>& tiles, int epsg,
                                  const Eigen::Vector3d& origin_utm_h, const std::filesystem::path& h5,
                                  const std::filesystem::path& ply);

}  // namespace satsplat::mosaic
