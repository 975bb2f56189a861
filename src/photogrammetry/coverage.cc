#include "photogrammetry/coverage.h"

#include <algorithm>
#include <cmath>

#include "util/error.h"

namespace satsplat::photogrammetry {

CellRect LargestTrueRectangle(const std::vector<char>& mask, int rows, int cols) {
  SATSPLAT_CHECK(rows >= 0 && cols >= 0 && mask.size() == std::size_t(rows) * std::size_t(cols),
                 "mask of {} cells for {} x {}", mask.size(), rows, cols);
  // Row by row, the heights of the runs of true cells ending at the row, and the largest rectangle under that
  // histogram with a stack of increasing heights.
  std::vector<int> height(std::size_t(cols) + 1, 0);  // a zero sentinel at the end flushes the stack
  std::vector<int> stack;
  CellRect best;
  long best_area = 0;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) height[std::size_t(c)] = mask[std::size_t(r) * cols + c] ? height[c] + 1 : 0;
    stack.clear();
    for (int c = 0; c <= cols; ++c) {
      while (!stack.empty() && height[std::size_t(stack.back())] >= height[std::size_t(c)]) {
        const int h = height[std::size_t(stack.back())];
        stack.pop_back();
        const int left = stack.empty() ? 0 : stack.back() + 1;
        const long area = long(h) * long(c - left);
        if (area > best_area) best_area = area, best = {r - h + 1, left, h, c - left};
      }
      stack.push_back(c);
    }
  }
  return best;
}

CoverageGrid::CoverageGrid(const std::vector<io::SatImage>& images, const geo::UtmZone& zone, double lo, double hi,
                           double grid_step_m)
    : images_(int(images.size())) {
  SATSPLAT_CHECK(grid_step_m > 0 && lo <= hi, "bad coverage grid (step {}, heights {}..{})", grid_step_m, lo, hi);
  if (images.empty()) return;
  const geo::TileFrame utm(zone, Eigen::Vector3d::Zero());
  // The union of the footprints at both heights bounds the grid.
  double e0 = 1e300, n0 = 1e300, e1 = -1e300, n1 = -1e300;
  for (const auto& im : images) {
    for (double h : {lo, hi})
      for (int k = 0; k < 4; ++k) {
        // The image's outer pixel edges (pixel centres at integers, the RPC convention).
        const Eigen::Vector2d px((k & 1) ? im.width - 0.5 : -0.5, (k & 2) ? im.height - 0.5 : -0.5);
        const Eigen::Vector2d ll = im.rpc.Localize(px, h);
        const Eigen::Vector3d en = utm.TileFromLonLatH({ll.x(), ll.y(), h});
        e0 = std::min(e0, en.x()), e1 = std::max(e1, en.x());
        n0 = std::min(n0, en.y()), n1 = std::max(n1, en.y());
      }
  }
  if (!(e1 > e0 && n1 > n0)) return;
  const double side = std::max(e1 - e0, n1 - n0);
  cell_ = grid_step_m * std::max(1.0, std::ceil(side / kCoverageGridCells / grid_step_m));
  e0_ = std::floor(e0 / cell_) * cell_, n1_ = std::ceil(n1 / cell_) * cell_;
  cols_ = int(std::ceil((e1 - e0_) / cell_)), rows_ = int(std::ceil((n1_ - n0) / cell_));
  // Which grid vertices each image sees at both heights; a cell is seen when its four corners are.
  const int vc = cols_ + 1, vr = rows_ + 1;
  count_.assign(std::size_t(rows_) * std::size_t(cols_), 0);
  std::vector<char> seen(std::size_t(vr) * std::size_t(vc));
  std::vector<Eigen::Vector3d> llh(2 * seen.size());
  for (int r = 0; r < vr; ++r)
    for (int c = 0; c < vc; ++c)
      for (int k = 0; k < 2; ++k)
        llh[2 * (std::size_t(r) * vc + c) + k] =
            utm.LonLatHFromTile({e0_ + c * cell_, n1_ - r * cell_, k ? hi : lo});
  for (const auto& im : images) {
    for (std::size_t v = 0; v < seen.size(); ++v) {
      bool in = true;
      for (int k = 0; k < 2 && in; ++k) {
        const Eigen::Vector2d px = im.rpc.Project(llh[2 * v + k]);
        in = px.x() >= -0.5 && px.y() >= -0.5 && px.x() <= im.width - 0.5 && px.y() <= im.height - 0.5;
      }
      seen[v] = in;
    }
    for (int r = 0; r < rows_; ++r)
      for (int c = 0; c < cols_; ++c) {
        const std::size_t v = std::size_t(r) * vc + c;
        if (seen[v] && seen[v + 1] && seen[v + vc] && seen[v + vc + 1]) ++count_[std::size_t(r) * cols_ + c];
      }
  }
}

std::optional<geo::UtmBox> CoverageGrid::LargestAreaSeenBy(int min_images) const {
  SATSPLAT_CHECK(min_images >= 1, "a coverage needs at least one image (got {})", min_images);
  if (min_images > images_ || count_.empty()) return std::nullopt;
  std::vector<char> mask(count_.size());
  for (std::size_t i = 0; i < count_.size(); ++i) mask[i] = count_[i] >= min_images;
  const CellRect rect = LargestTrueRectangle(mask, rows_, cols_);
  if (rect.rows == 0) return std::nullopt;
  return geo::UtmBox{e0_ + rect.col0 * cell_, n1_ - (rect.row0 + rect.rows) * cell_,
                     e0_ + (rect.col0 + rect.cols) * cell_, n1_ - rect.row0 * cell_};
}

std::optional<geo::UtmBox> CommonCoverage(const std::vector<io::SatImage>& images, const geo::UtmZone& zone,
                                          double lo, double hi, int min_images, double grid_step_m) {
  return CoverageGrid(images, zone, lo, hi, grid_step_m).LargestAreaSeenBy(min_images);
}

}  // namespace satsplat::photogrammetry
