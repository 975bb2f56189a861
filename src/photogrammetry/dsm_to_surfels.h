#pragma once
// Photogrammetric initialisation, last step: a DSM (from ASP, s2p or our own stereo) becomes 2D Gaussian surfels
// with the paper's area-weighted sampling (SatSplatDiff, "Photogrammetric initialization"): every valid DSM cell
// gets surfels in proportion to its local surface area a = |dx x dy|, so steep cells (facades between a roof and
// the ground) receive more of them than flat ones.

#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <optional>

#include "geo/frame.h"
#include "io/raster.h"
#include "splat/surfels.h"

namespace satsplat::photogrammetry {

// A north-up DSM in the tile frame: dsm.at(0, row, col) is the tile-frame height z (metres above h0) of the
// centre of cell (row, col), at x = x0 + col * gsd, y = y0 - row * gsd (rows go south). Cells that are NaN,
// infinite or equal to `nodata` are invalid.
struct DsmGrid {
  io::Image dsm;
  double x0 = 0, y0 = 0;  // tile-frame x, y of the centre of cell (row 0, col 0)
  double gsd = 0.5;       // cell size, metres
  std::optional<float> nodata;

  bool Valid(int row, int col) const;
  double X(int col) const { return x0 + col * gsd; }
  double Y(int row) const { return y0 - row * gsd; }
};

// The tile-frame x/y footprint of the grid: from the outer edges of its corner cells.
Eigen::AlignedBox2d FootprintOf(const DsmGrid& grid);

// Reads band 1 of a DSM GeoTIFF into the tile frame (x = E - E0, y = N - N0, z = value - h0; the DSM's values are
// taken as heights in the frame's vertical datum, ellipsoidal heights for satsplat, with no geoid conversion).
// When `box` (tile-frame x/y) is given, the grid is cropped to the cells that intersect it. Throws FileError
// naming the file when it has no georeference, its CRS is not the frame's UTM zone (naming both EPSG codes), it
// is rotated or not north-up, its cells are not square, or it does not cover `box`.
DsmGrid ReadDsmInTileFrame(const std::filesystem::path& path, const geo::TileFrame& frame,
                           const std::optional<Eigen::AlignedBox2d>& box = std::nullopt);

// Surfels per cell: a flat cell gets kDefaultSamplesPerFlatCell on average, a cell of area a (m^2) gets
// samples_per_flat_cell * a / gsd^2 on average (stochastic rounding), at most kDefaultMaxSamplesPerCell, so that
// a 30 m wall does not swamp the model.
inline constexpr double kDefaultSamplesPerFlatCell = 1.0;
inline constexpr int kDefaultMaxSamplesPerCell = 8;
// Surfel scale s = k * sqrt(a / n) (both axes; a / n is the surface area each of the cell's n samples stands
// for): k = 1 makes the standard deviation the sample spacing, the nearest-neighbour scale that 3DGS and 2DGS
// initialise with, so that jittered neighbours still overlap into a closed surface.
inline constexpr double kDefaultScalePerSpacing = 1.0;
// Initial opacity sigmoid(logit) = 0.9: the paper's initialisation is a solid surface, not a cloud.
inline constexpr double kDefaultInitialOpacity = 0.9;
// Every feature channel starts at this albedo; training initialises the albedo from the images later.
inline constexpr double kDefaultInitialAlbedo = 0.5;
inline constexpr int kDefaultFeatureChannels = 3;

struct DsmToSurfelsOptions {
  double samples_per_flat_cell = kDefaultSamplesPerFlatCell;
  int max_samples_per_cell = kDefaultMaxSamplesPerCell;
  double scale_per_spacing = kDefaultScalePerSpacing;
  double initial_opacity = kDefaultInitialOpacity;
  double initial_albedo = kDefaultInitialAlbedo;
  std::uint64_t seed = 1;
  int channels = kDefaultFeatureChannels;

  // Throws satsplat::Error for a non-positive sample density or cap, scale factor or channel count, or an
  // opacity outside (0, 1).
  void Check() const;
};

// Per-cell geometry of the DSM surface (exposed for tests and for diagnostics).
struct DsmCellGeometry {
  Eigen::Vector3d dx;      // tangent along +x: (gsd, 0, dz/dx gsd), central differences, one-sided at nodata
  Eigen::Vector3d dy;      // tangent along +y: (0, gsd, dz/dy gsd)
  double area = 0;         // |dx x dy|, m^2
  Eigen::Vector3d normal;  // normalised dx x dy (always z >= 0: pointing up)
};
DsmCellGeometry CellGeometry(const DsmGrid& grid, int row, int col);

// Fills the invalid cells of the grid (stereo DSMs leave holes at occlusions, in shadows and on poor texture)
// from their valid neighbours, onion-peel fashion: in each round, every invalid cell with at least one valid
// 8-neighbour from the previous rounds takes the mean of those neighbours (an inverse-distance-like fill, as
// gdal_fillnodata's, that keeps the hole's rim continuous). Holes left as they are have no surfels, so they
// render black in every view and neither cast nor receive shadows; the paper ("Initialization sensitivity")
// names incomplete DSMs as what makes shadow casting reinforce wrong geometry. Returns the number of cells
// filled; a grid with no valid cell is left as it is (0).
int FillDsmHoles(DsmGrid* grid);

// The DSM as surfels (tile frame). For each valid cell, n = stochastic_round(min(cap, density * a / gsd^2))
// samples within the cell's footprint, on the DSM's piecewise-linear surface through the cell centre and the
// midpoints to its four neighbours: one plane per quadrant of the cell, a quadrant picked in proportion to its
// area, a uniform position within it. So the samples of a facade cell lie between its own height and half-way to
// its low or high neighbour, and a wall is covered from both sides (the roof edge cell above, the ground cell
// below). Orientation from the central-difference tangents (third rotation column = the normal), isotropic
// scales k sqrt(a / n), the given opacity and constant features. Deterministic for a seed.
splat::Surfels<float> DsmToSurfels(const DsmGrid& grid, const DsmToSurfelsOptions& options);

}  // namespace satsplat::photogrammetry
