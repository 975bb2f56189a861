#include "mosaic/mosaic.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <optional>

#include "io/model_store.h"
#include "io/raster.h"
#include "util/error.h"
#include "util/timer.h"

namespace satsplat::mosaic {
namespace fs = std::filesystem;

namespace {
// Bound on the nearest-centre index's buckets per axis (its memory), whatever the centres' layout.
constexpr double kMaxBucketsPerAxis = 4096;
}  // namespace

BisectorPartition::BisectorPartition(const std::vector<MosaicTile>& tiles) {
  for (const auto& t : tiles) centres_.emplace_back(t.centre_e, t.centre_n);
  if (centres_.empty()) return;
  // The smallest spacing of distinct centres, through a sort along x (a plan's tiles: rows of equal spacing).
  std::vector<int> order(centres_.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = int(i);
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return centres_[std::size_t(a)].x() < centres_[std::size_t(b)].x(); });
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < order.size(); ++i)
    for (std::size_t j = i + 1; j < order.size(); ++j) {
      const Eigen::Vector2d& a = centres_[std::size_t(order[i])];
      const Eigen::Vector2d& b = centres_[std::size_t(order[j])];
      if (b.x() - a.x() >= best) break;
      const double d = (a - b).norm();
      if (d > 0) best = std::min(best, d);
    }
  if (std::isfinite(best)) spacing_ = best;
  Eigen::Vector2d lo = centres_[0], hi = centres_[0];
  for (const auto& c : centres_) lo = lo.cwiseMin(c), hi = hi.cwiseMax(c);
  const Eigen::Vector2d span = (hi - lo).cwiseMax(Eigen::Vector2d::Constant(1e-9));
  // About one centre per bucket: a cell of the smallest spacing, unless that makes more buckets than centres.
  bucket_cell_ = std::max(spacing_, std::sqrt(span.x() * span.y() / double(centres_.size())));
  bucket_cell_ = std::max({bucket_cell_, span.x() / kMaxBucketsPerAxis, span.y() / kMaxBucketsPerAxis});
  bucket_x0_ = lo.x(), bucket_y0_ = lo.y();
  bucket_w_ = int(std::floor(span.x() / bucket_cell_)) + 1;
  bucket_h_ = int(std::floor(span.y() / bucket_cell_)) + 1;
  buckets_.resize(std::size_t(bucket_w_) * std::size_t(bucket_h_));
  for (int i = 0; i < int(centres_.size()); ++i) {
    const int bx =
        std::min(bucket_w_ - 1, int(std::floor((centres_[std::size_t(i)].x() - bucket_x0_) / bucket_cell_)));
    const int by =
        std::min(bucket_h_ - 1, int(std::floor((centres_[std::size_t(i)].y() - bucket_y0_) / bucket_cell_)));
    buckets_[std::size_t(by) * std::size_t(bucket_w_) + std::size_t(bx)].push_back(i);
  }
}

double BisectorPartition::Distance2(int tile, double e, double n) const {
  return (centres_[std::size_t(tile)] - Eigen::Vector2d(e, n)).squaredNorm();
}

int BisectorPartition::Nearest(double e, double n) const {
  if (centres_.empty()) return -1;
  // Rings of buckets around the query's bucket (clamped to the grid), until the ring's nearest possible point
  // is farther than the best centre found.
  const int qx = std::clamp(int(std::floor((e - bucket_x0_) / bucket_cell_)), 0, bucket_w_ - 1);
  const int qy = std::clamp(int(std::floor((n - bucket_y0_) / bucket_cell_)), 0, bucket_h_ - 1);
  // Distance from the query to its clamped bucket: rings are counted from there.
  const double ox = std::max({0.0, bucket_x0_ - e, e - (bucket_x0_ + bucket_w_ * bucket_cell_)});
  const double oy = std::max({0.0, bucket_y0_ - n, n - (bucket_y0_ + bucket_h_ * bucket_cell_)});
  const double outside = std::hypot(ox, oy);
  int best = -1;
  double best_d2 = std::numeric_limits<double>::infinity();
  const int max_ring = std::max(bucket_w_, bucket_h_);
  for (int ring = 0; ring <= max_ring; ++ring) {
    const double reach = std::max(outside, (ring - 1) * bucket_cell_);  // no centre in this ring is nearer
    if (best >= 0 && ring > 0 && reach > 0 && reach * reach > best_d2) break;
    for (int by = qy - ring; by <= qy + ring; ++by) {
      if (by < 0 || by >= bucket_h_) continue;
      for (int bx = qx - ring; bx <= qx + ring; ++bx) {
        if (bx < 0 || bx >= bucket_w_) continue;
        if (std::max(std::abs(bx - qx), std::abs(by - qy)) != ring) continue;
        for (int i : buckets_[std::size_t(by) * std::size_t(bucket_w_) + std::size_t(bx)]) {
          const double d2 = Distance2(i, e, n);
          if (d2 < best_d2 || (d2 == best_d2 && i < best)) best = i, best_d2 = d2;
        }
      }
    }
  }
  return best;
}

double BisectorPartition::BlendWeight(double d2, double d2_min, double band_m) const {
  return std::max(0.0, 0.5 - (d2 - d2_min) / (2.0 * spacing_ * band_m));
}

namespace {

// A tile DSM placed on the mosaic grid.
struct PlacedDsm {
  int tile = 0;
  std::unique_ptr<io::RasterFile> file;
  int col0 = 0, row0 = 0, width = 0, height = 0;  // its window on the mosaic grid
  std::optional<double> nodata;
};

PlacedDsm Place(int index, const MosaicTile& t, const MosaicGrid& grid) {
  PlacedDsm p;
  p.tile = index;
  p.file = std::make_unique<io::RasterFile>(t.dsm);
  const std::string name = t.dsm.string();
  const auto g = p.file->georeference();
  if (!g) FailFile(name, "has no georeferencing");
  if (g->epsg != grid.epsg) FailFile(name, "is in EPSG:{}, the mosaic in EPSG:{}", g->epsg, grid.epsg);
  const auto& gt = g->geotransform;
  if (gt[2] != 0 || gt[4] != 0 || std::abs(gt[1] - grid.gsd) > 1e-9 * grid.gsd ||
      std::abs(gt[5] + grid.gsd) > 1e-9 * grid.gsd) {
    FailFile(name, "has cells of {} x {} m, the mosaic {} m north-up", gt[1], -gt[5], grid.gsd);
  }
  const double fc = (gt[0] - grid.e0) / grid.gsd, fr = (grid.n1 - gt[3]) / grid.gsd;
  if (std::abs(fc - std::round(fc)) > kGridAlignmentCells || std::abs(fr - std::round(fr)) > kGridAlignmentCells) {
    FailFile(name, "is not on the mosaic's grid (offset {:.4f}, {:.4f} cells)", fc - std::round(fc),
             fr - std::round(fr));
  }
  p.col0 = int(std::lround(fc)), p.row0 = int(std::lround(fr));
  p.width = p.file->width(), p.height = p.file->height();
  p.nodata = p.file->nodata();
  return p;
}

}  // namespace

DsmMosaicStats MosaicDsm(const std::vector<MosaicTile>& tiles, const MosaicGrid& grid,
                         const DsmMosaicOptions& options, const fs::path& out) {
  Timer timer;
  SATSPLAT_CHECK(grid.width > 0 && grid.height > 0 && grid.gsd > 0, "empty mosaic grid for {}", out.string());
  if (options.blend_band_m < 0) Fail("the blend band must not be negative (got {} m)", options.blend_band_m);
  const BisectorPartition partition(tiles);
  std::vector<PlacedDsm> placed;
  for (int i = 0; i < int(tiles.size()); ++i) {
    if (!tiles[std::size_t(i)].dsm.empty()) placed.push_back(Place(i, tiles[std::size_t(i)], grid));
  }
  io::GeoTiffOptions go;
  go.nodata = kDsmNodata;
  go.georeference = io::GeoReference{{grid.e0, grid.gsd, 0, grid.n1, 0, -grid.gsd}, grid.epsg, ""};
  io::GeoTiffBlockWriter writer(out, grid.width, grid.height, 1, go);
  DsmMosaicStats stats;
  stats.tiles = int(placed.size());
  const int bs = io::GeoTiffBlockWriter::kBlockSize;
  const bool blend = options.blend_band_m > 0;
  for (int br = 0; br < grid.height; br += bs)
    for (int bc = 0; bc < grid.width; bc += bs) {
      const int bw = std::min(bs, grid.width - bc), bh = std::min(bs, grid.height - br);
      // The tiles whose DSM meets this block, with the part of it they cover.
      struct Window {
        const PlacedDsm* dsm;
        int c0, r0;  // block coordinates of the window's first cell
        io::Image data;
      };
      std::vector<Window> windows;
      for (const PlacedDsm& p : placed) {
        const int c0 = std::max(bc, p.col0), c1 = std::min(bc + bw, p.col0 + p.width);
        const int r0 = std::max(br, p.row0), r1 = std::min(br + bh, p.row0 + p.height);
        if (c0 >= c1 || r0 >= r1) continue;
        windows.push_back(
            {&p, c0 - bc, r0 - br, p.file->ReadWindow(c0 - p.col0, r0 - p.row0, c1 - c0, r1 - r0, {1})});
      }
      io::Image block(bw, bh, 1, kDsmNodata);
      std::vector<std::pair<double, float>> cand;  // (squared distance, value) of the covering tiles
      for (int r = 0; r < bh; ++r)
        for (int c = 0; c < bw; ++c) {
          const double e = grid.e0 + (bc + c + 0.5) * grid.gsd, n = grid.n1 - (br + r + 0.5) * grid.gsd;
          cand.clear();
          int best = -1;
          double best_d2 = std::numeric_limits<double>::infinity();
          for (const Window& w : windows) {
            const int wc = c - w.c0, wr = r - w.r0;
            if (wc < 0 || wr < 0 || wc >= w.data.width || wr >= w.data.height) continue;
            const float v = w.data.at(0, wr, wc);
            if (!std::isfinite(v) || (w.dsm->nodata && v == float(*w.dsm->nodata))) continue;
            const double d2 = partition.Distance2(w.dsm->tile, e, n);
            // Ties go to the lowest tile index: windows are in tile order and only a strictly nearer one wins.
            if (d2 < best_d2) best_d2 = d2, best = int(cand.size());
            cand.emplace_back(d2, v);
          }
          if (best < 0) continue;
          ++stats.valid_cells;
          if (!blend || cand.size() == 1) {
            block.at(0, r, c) = cand[std::size_t(best)].second;
            continue;
          }
          double sw = 0, sv = 0;
          for (const auto& [d2, v] : cand) {
            const double wgt = partition.BlendWeight(d2, best_d2, options.blend_band_m);
            sw += wgt, sv += wgt * double(v);
          }
          block.at(0, r, c) = float(sv / sw);
        }
      writer.WriteWindow(bc, br, block);
    }
  stats.cells = std::int64_t(grid.width) * grid.height;
  writer.Commit(options.cloud_optimized);
  stats.seconds = timer.Seconds();
  return stats;
}

GaussianMergeStats MergeGaussians(const std::vector<MosaicTile>& tiles, int epsg,
                                  const Eigen::Vector3d& origin_utm_h, const fs::path& h5, const fs::path& ply) {
  Timer timer;
  const BisectorPartition partition(tiles);
  GaussianMergeStats stats;
  // Pass 1: which Gaussians each tile keeps, from their centres alone (the output announces its size up front).
  std::map<int, std::vector<int>> kept;
  int channels = -1;
  auto keep_of = [&](int t, const io::StoredPositions& m) {
    const std::string name = tiles[std::size_t(t)].model_h5.string();
    if (m.utm_epsg != epsg) FailFile(name, "is in EPSG:{}, the merge in EPSG:{}", m.utm_epsg, epsg);
    if (channels >= 0 && m.channels != channels) {
      FailFile(name, "has {} feature channels, the other tiles {}", m.channels, channels);
    }
    channels = m.channels;
    std::vector<int> keep;
    for (int i = 0; i < int(m.means_in_tile.rows()); ++i) {
      const double e = double(m.means_in_tile(i, 0)) + m.origin_utm_h.x();
      const double n = double(m.means_in_tile(i, 1)) + m.origin_utm_h.y();
      if (partition.Nearest(e, n) == t) keep.push_back(i);
    }
    return keep;
  };
  std::int64_t total = 0;
  for (int t = 0; t < int(tiles.size()); ++t) {
    if (tiles[std::size_t(t)].model_h5.empty()) continue;
    // Only the centres decide: the other arrays are read in pass 2, for the tiles that keep something.
    const io::StoredPositions m = io::ReadModelPositionsHdf5(tiles[std::size_t(t)].model_h5);
    kept[t] = keep_of(t, m);
    stats.read += m.means_in_tile.rows();
    total += std::int64_t(kept[t].size());
    ++stats.tiles;
  }
  if (channels < 0) channels = 3;
  std::map<std::string, std::string> attrs{{"merged_tiles", std::to_string(stats.tiles)},
                                           {"merge_rule", "nearest tile centre (perpendicular bisectors)"}};
  io::ModelStreamWriter writer(h5, ply, epsg, origin_utm_h, total, channels, attrs);
  // Pass 2: append each tile's kept Gaussians, translated into the merged frame (one zone: a translation).
  for (const auto& [t, keep] : kept) {
    if (keep.empty()) continue;
    const io::StoredModel m = io::ReadModelHdf5(tiles[std::size_t(t)].model_h5);
    splat::Surfels<float> s;
    s.Resize(int(keep.size()), channels);
    const Eigen::Vector3d shift = m.origin_utm_h - origin_utm_h;
    for (int k = 0; k < int(keep.size()); ++k) {
      const int i = keep[std::size_t(k)];
      for (int a = 0; a < 3; ++a) s.means_in_tile(k, a) = float(double(m.surfels.means_in_tile(i, a)) + shift(a));
      s.quats.row(k) = m.surfels.quats.row(i);
      s.log_scales.row(k) = m.surfels.log_scales.row(i);
      s.opacity_logits(k) = m.surfels.opacity_logits(i);
      s.features.row(k) = m.surfels.features.row(i);
    }
    writer.Append(s);
  }
  writer.Commit();
  stats.kept = total;
  stats.seconds = timer.Seconds();
  return stats;
}

}  // namespace satsplat::mosaic
