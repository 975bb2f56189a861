#pragma once
// Photogrammetric initialisation, last step: a DSM (from ASP, s2p or our own stereo) becomes 2D Gaussian surfels
// with the paper's area-weighted sampling (SatSplatDiff, "Photogrammetric initialization"): every valid DSM cell
// gets surfels in proportion to its local surface area a = |dx x dy|, so steep cells (facades between a roof and
// the ground) receive more of them than flat ones.

#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <vector>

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

// Ground candidates: a second surface hypothesis under the DSM's steep, raised cells. Stereo DSMs interpolate
// the strips that one image of the pair cannot see beside a building (a slope from the roof edge out over the
// ground, on the occluded side); their surfels sit metres above the true ground, and a gradient step moves a
// surfel only as far as the image texture around its projection reaches, so the optimisation cannot carry them
// down. The candidates put the alternative, flat surfels at the local ground level, below those cells, so that the
// image term can choose between the two surfaces through opacity (the upper one fades where the lower one
// explains the views better). satsplat's addition (the paper starts from the DSM's surface only); measured in
// docs/benchmarks.md, "Ground candidates".
//
// The local ground level of a cell: within the square window of side `window_m` around it, the median of the
// valid heights at most `ground_band_m` above the window's `ground_quantile` quantile (a low quantile rather than
// the minimum, so that the DSM's noise does not pull the level down).
inline constexpr double kDefaultGroundWindowM = 16.0;  // wider than the strips (6-10 m beside 10-30 m buildings)
inline constexpr double kDefaultGroundQuantile = 0.05;
inline constexpr double kDefaultGroundBandM = 1.0;
// A cell gets a candidate when its slope is at least this steep (the interpolated strips are 30-60 deg; roofs,
// roads and most terrain are flatter) ...
inline constexpr double kDefaultCandidateMinSlopeDeg = 30.0;
// ... and it is at least this far above the local ground (a kerb or a car is not an occlusion strip).
inline constexpr double kDefaultCandidateMinHeightM = 2.0;
// The candidates' opacity, and that of the DSM's own surfels over them (the tile job sets those): the upper layer
// starts the fainter, 0.3 per surfel (about 4 overlap on a 45 deg cell: 1 - 0.7^4 = 0.76 together), so that the
// images can reveal the ground where they see it and restore the DSM's surface where they see that. Tuned on tiny
// and small (docs/benchmarks.md, "Ground candidates": the other pairs tried helped less).
inline constexpr double kDefaultCandidateOpacity = 0.7;
inline constexpr double kDefaultUpperOpacity = 0.3;

struct GroundCandidateOptions {
  double window_m = kDefaultGroundWindowM;
  double ground_quantile = kDefaultGroundQuantile;
  double ground_band_m = kDefaultGroundBandM;
  double min_slope_deg = kDefaultCandidateMinSlopeDeg;
  double min_height_m = kDefaultCandidateMinHeightM;
  double opacity = kDefaultCandidateOpacity;
  double scale_per_spacing = 0.5;  // surfel std over the cell size (as initialise.scale_per_spacing)
  double albedo = kDefaultInitialAlbedo;
  int channels = kDefaultFeatureChannels;

  // Throws satsplat::Error naming the option for a value out of range.
  void Check() const;
};

// The local ground level (tile-frame z) at a valid cell, as defined above. Exposed for tests.
double LocalGroundLevel(const DsmGrid& grid, int row, int col, const GroundCandidateOptions& options);

// One flat surfel (normal up) at the centre of each candidate cell, at its local ground level; the given opacity,
// scale scale_per_spacing * gsd and constant features. Deterministic. `cells` marks the candidate cells
// (row-major, 1 = has a candidate) so that the caller can give the DSM's own surfels there the same footing.
struct GroundCandidateSet {
  splat::Surfels<float> surfels{0, kDefaultFeatureChannels};
  std::vector<char> cells;
};
GroundCandidateSet GroundCandidates(const DsmGrid& grid, const GroundCandidateOptions& options);

// The DSM cell whose footprint holds the tile-frame point (x, y), or -1 outside the grid (row-major index).
long CellIndexAt(const DsmGrid& grid, double x, double y);

}  // namespace satsplat::photogrammetry
