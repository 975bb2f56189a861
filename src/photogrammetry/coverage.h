#pragma once
// What a set of images covers: the area of interest that enough images see at every height of a range
// (io::HeightRangeOf gives the default range) (docs/architecture.md, "Distribution: plan, run, mosaic (tiling,
// cluster, mosaic)"). `satsplat plan`, `satsplat stereo` and the tile job's stereo stage take their area from
// here when the user names none.

#include <optional>
#include <string>
#include <vector>

#include "geo/frame.h"
#include "geo/utm_box.h"
#include "io/dataset.h"

namespace satsplat::photogrammetry {

// The coverage grid has at most this many cells along the longer side of the images' union (its cells are
// whole multiples of the grid step, so the area it returns lies on the step's grid).
inline constexpr int kCoverageGridCells = 256;

// Which images see each cell of a grid over the images' union, in `zone`: a cell is seen by an image when each
// of its corners, at both heights lo and hi, projects inside the image. Cells are whole multiples of
// `grid_step_m` (at most kCoverageGridCells along the longer side), so the areas it returns lie on the step's
// grid.
class CoverageGrid {
 public:
  CoverageGrid(const std::vector<io::SatImage>& images, const geo::UtmZone& zone, double lo, double hi,
               double grid_step_m);
  int images() const { return images_; }
  // The largest axis-aligned box of cells each seen by at least `min_images` images: the area a tiled run or a
  // stereo DSM can be made over without a border that too few images see. Empty when no cell is.
  std::optional<geo::UtmBox> LargestAreaSeenBy(int min_images) const;

 private:
  int images_ = 0, rows_ = 0, cols_ = 0;
  double cell_ = 0, e0_ = 0, n1_ = 0;  // cell size and the grid's north-west corner
  std::vector<int> count_;             // row-major, images per cell
};

// CoverageGrid(images, zone, lo, hi, grid_step_m).LargestAreaSeenBy(min_images).
std::optional<geo::UtmBox> CommonCoverage(const std::vector<io::SatImage>& images, const geo::UtmZone& zone,
                                          double lo, double hi, int min_images, double grid_step_m);

// The largest rectangle of true cells of a row-major `rows` x `cols` mask: {row0, col0, rows, cols}, all zero
// when the mask has no true cell. Ties: the first found scanning rows from the top.
struct CellRect {
  int row0 = 0, col0 = 0, rows = 0, cols = 0;
};
CellRect LargestTrueRectangle(const std::vector<char>& mask, int rows, int cols);

}  // namespace satsplat::photogrammetry
