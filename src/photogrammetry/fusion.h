#pragma once
// Fusion of the triangulated points of several stereo pairs into the tile's DSM (paper, "Photogrammetric
// initialization"; issue 13). Each pair's points are averaged per cell (Gaussian-weighted within about a cell of
// its centre, as ASP's point2dem does); across pairs the cell takes the median of the pair values that agree with
// their median (a robust vote: one wrong pair is outvoted), small isolated blobs are
// removed and holes are filled, with a per-cell count layer that tells measured cells (the number of agreeing
// pairs) from filled ones (0).
//
// The grid is the one of eval and of the model DSM export (jobs/model_dsm.cc): over the tile box [x0, x1] x
// [y0, y1] (tile frame), lround((x1 - x0) / gsd) columns and lround((y1 - y0) / gsd) rows, north-up, cell
// (row, col) centred at (x0 + (col + 0.5) gsd, y1 - (row + 0.5) gsd); in UTM the geotransform is (E0 + x0, gsd,
// 0, N0 + y1, 0, -gsd) with (E0, N0, h0) the tile frame's origin.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "io/raster.h"
#include "photogrammetry/dsm_to_surfels.h"

namespace satsplat::geo {
class TileFrame;
}

namespace satsplat::photogrammetry {

// Cell size: the grid of eval and mosaic (issue 13: 0.5 m default).
inline constexpr double kFusionGsdM = 0.5;
// Pair values within this of the pairs' median agree (issue 13: "for example within 3 m"): a few disparity
// pixels at the usual 5-30 deg intersection angles, well above a good pair's noise, well below a storey.
inline constexpr double kFusionAgreeM = 3.0;
// A cell is measured when at least this many pairs agree (issue 13). With a single pair it is 1 (and the
// result says so).
inline constexpr int kFusionMinPairs = 2;
// Measured regions (8-connected cells whose neighbours differ by at most blob_step_m) smaller than this are
// removed: 25 cells are 5 x 5 cells, the footprint of one 5 px matching window at 0.5 m GSD
// (kSgbmBlockSize), below which a region is no independent measurement (the DSM analogue of the matcher's
// speckle filter).
inline constexpr int kFusionMinBlobCells = 25;
// Height step that still connects two neighbouring cells in the blob search (the agreement tolerance).
inline constexpr double kFusionBlobStepM = kFusionAgreeM;
// Holes (8-connected unmeasured cells) up to this size are small, larger ones (water, occlusions, shadows)
// large: 25 cells (a 2.5 x 2.5 m gap) is what the matcher's window smooths over anyway.
inline constexpr int kFusionSmallHoleCells = 25;
// Per pair, a cell takes the Gaussian-weighted mean of the pair's points within search_radius_m of its centre,
// weight exp(-s (distance / gsd)^2) with s = ln 4 (0.25 at one cell): ASP point2dem's defaults
// (--search-radius-factor about 1 cell, --gaussian-sigma-factor -log(0.25)). Triangulated points come at about
// one per cell at the images' GSD, unevenly: binning alone leaves a fifth of the cells of each pair empty, and
// requiring two pairs compounds it. 0 radius: the plain mean of the points inside the cell.
inline constexpr double kFusionSearchRadiusCells = 1.0;
inline constexpr double kFusionGaussianFactor = 1.3862943611198906;  // ln 4
// No-data value of the written height GeoTIFF (the model DSM export's, jobs/model_dsm.h).
inline constexpr float kFusedDsmNodata = -9999.0f;

struct FusionOptions {
  double gsd_m = kFusionGsdM;
  // Negative: kFusionSearchRadiusCells * gsd_m; 0: binning (mean of the points inside each cell).
  double search_radius_m = -1.0;
  double agree_m = kFusionAgreeM;
  int min_pairs = kFusionMinPairs;
  int min_blob_cells = kFusionMinBlobCells;  // 0 or 1: no blob removal
  double blob_step_m = kFusionBlobStepM;
  int small_hole_cells = kFusionSmallHoleCells;
  bool fill_small_holes = true;
  bool fill_large_holes = true;

  void Check() const;
};

// One pair's points, tile frame (metres).
struct PairPoints {
  std::string name;
  std::vector<Eigen::Vector3d> points;
};

struct FusionStats {
  std::int64_t cells = 0;
  std::int64_t measured_cells = 0;        // count > 0 in the result
  std::int64_t rejected_disagree = 0;     // cells with pair values but fewer than min_pairs agreeing
  std::int64_t blob_removed_cells = 0;    // measured cells removed as small blobs
  std::int64_t small_hole_cells = 0;      // cells filled in small holes
  std::int64_t large_hole_cells = 0;      // cells filled in large holes
  std::int64_t unfilled_cells = 0;        // no data in the result
  std::vector<std::int64_t> pair_cells;   // cells each pair gave a value (in the order of the input)
  std::vector<std::int64_t> pair_points;  // points of each pair that fell on the grid
  int min_pairs_used = 0;                 // options.min_pairs, or 1 with only one pair
  double completeness = 0;                // measured_cells / cells
};

struct FusedDsm {
  // Heights (tile frame z) at the cell centres; grid.dsm.at(0, row, col), kFusedDsmNodata where nothing was
  // measured or filled. grid.x0, y0 are the centre of cell (0, 0), as DsmGrid says.
  DsmGrid grid;
  // Per cell: the number of agreeing pairs of a measured cell, 0 for a filled or empty cell (grid.Valid() tells
  // those apart).
  std::vector<std::uint8_t> count;
  Eigen::AlignedBox2d box;  // the tile box the grid covers
  FusionStats stats;
  std::vector<std::string> warnings;
};

// Fuses the pairs' points over `box` (tile frame x/y). Throws satsplat::Error for an empty box, a box of
// fewer than one cell, no pairs, or more than 255 pairs (the count layer's range).
FusedDsm FuseDsm(const std::vector<PairPoints>& pairs, const Eigen::AlignedBox2d& box,
                 const FusionOptions& options = {});

// Writes the fused DSM as a Float32 GeoTIFF in the frame's UTM zone (heights z + h0, nodata kFusedDsmNodata)
// and its count layer as a Byte GeoTIFF at `count_path` on the same grid.
void WriteFusedDsm(const FusedDsm& dsm, const geo::TileFrame& frame, const std::filesystem::path& path,
                   const std::filesystem::path& count_path);

}  // namespace satsplat::photogrammetry
