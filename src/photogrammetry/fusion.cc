#include "photogrammetry/fusion.h"

#include <algorithm>
#include <cmath>

#include "geo/frame.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {
namespace {

double Median(std::vector<double>* v) {
  const std::size_t n = v->size(), k = n / 2;
  std::nth_element(v->begin(), v->begin() + std::ptrdiff_t(k), v->end());
  if (n % 2 == 1) return (*v)[k];
  const double upper = (*v)[k];
  const double lower = *std::max_element(v->begin(), v->begin() + std::ptrdiff_t(k));
  return 0.5 * (lower + upper);
}

// 8-connected components of the cells where `in(i)` holds, neighbours joined when `joined(i, j)`; calls
// `visit(cells)` once per component.
template <typename In, typename Joined, typename Visit>
void Components(int w, int h, In&& in, Joined&& joined, Visit&& visit) {
  const std::size_t n = std::size_t(w) * std::size_t(h);
  std::vector<char> seen(n, 0);
  std::vector<std::size_t> component, stack;
  for (std::size_t s = 0; s < n; ++s) {
    if (seen[s] || !in(s)) continue;
    component.clear();
    stack.assign(1, s);
    seen[s] = 1;
    while (!stack.empty()) {
      const std::size_t i = stack.back();
      stack.pop_back();
      component.push_back(i);
      const int r = int(i / std::size_t(w)), c = int(i % std::size_t(w));
      for (int dr = -1; dr <= 1; ++dr)
        for (int dc = -1; dc <= 1; ++dc) {
          const int rr = r + dr, cc = c + dc;
          if ((dr == 0 && dc == 0) || rr < 0 || rr >= h || cc < 0 || cc >= w) continue;
          const std::size_t j = std::size_t(rr) * std::size_t(w) + std::size_t(cc);
          if (seen[j] || !in(j) || !joined(i, j)) continue;
          seen[j] = 1;
          stack.push_back(j);
        }
    }
    visit(component);
  }
}

}  // namespace

void FusionOptions::Check() const {
  SATSPLAT_CHECK_OPTION(std::isfinite(gsd_m) && gsd_m > 0, gsd_m, "must be finite and > 0");
  SATSPLAT_CHECK_OPTION(std::isfinite(search_radius_m) && search_radius_m <= 10 * gsd_m, search_radius_m,
                        "must be finite and at most 10 cells (negative: one cell)");
  SATSPLAT_CHECK_OPTION(std::isfinite(agree_m) && agree_m > 0, agree_m, "must be finite and > 0");
  SATSPLAT_CHECK_OPTION_RANGE(min_pairs, 1, 255);
  SATSPLAT_CHECK_OPTION_GE(min_blob_cells, 0);
  SATSPLAT_CHECK_OPTION_FINITE_GE(blob_step_m, 0.0);
  SATSPLAT_CHECK_OPTION_GE(small_hole_cells, 0);
}

FusedDsm FuseDsm(const std::vector<PairPoints>& pairs, const Eigen::AlignedBox2d& box,
                 const FusionOptions& options) {
  options.Check();
  if (pairs.empty()) Fail("DSM fusion needs at least one pair's points, got none");
  if (pairs.size() > 255)
    Fail("DSM fusion takes at most 255 pairs (the count layer is 8-bit), got {}", pairs.size());
  const double g = options.gsd_m;
  const double x0 = box.min().x(), y1 = box.max().y();
  const int w = box.isEmpty() ? 0 : int(std::lround(box.sizes().x() / g));
  const int h = box.isEmpty() ? 0 : int(std::lround(box.sizes().y() / g));
  if (w < 1 || h < 1)
    Fail("DSM fusion box [{}, {}] x [{}, {}] m holds no {} m cell", box.min().x(), box.max().x(), box.min().y(),
         box.max().y(), g);
  const std::size_t n = std::size_t(w) * std::size_t(h);
  const float nan = std::nanf("");

  FusedDsm out;
  out.box = box;
  out.grid.dsm = io::Image(w, h, 1, nan);
  out.grid.x0 = x0 + 0.5 * g;
  out.grid.y0 = y1 - 0.5 * g;
  out.grid.gsd = g;
  out.count.assign(n, 0);
  FusionStats& st = out.stats;
  st.cells = std::int64_t(n);
  st.min_pairs_used = options.min_pairs;
  if (pairs.size() == 1 && options.min_pairs > 1) {
    st.min_pairs_used = 1;
    out.warnings.push_back(fmt::format(
        "only one pair ('{}'): its cells are accepted without a second pair to confirm them (min_pairs {} not "
        "applied)",
        pairs[0].name, options.min_pairs));
  }

  // Per pair: the (weighted) mean height per cell.
  const double radius_cells =
      (options.search_radius_m < 0 ? kFusionSearchRadiusCells * g : options.search_radius_m) / g;
  std::vector<std::vector<float>> means(pairs.size());
  for (std::size_t p = 0; p < pairs.size(); ++p) {
    std::vector<double> sum(n, 0.0), weight(n, 0.0);
    std::int64_t on_grid = 0;
    for (const Eigen::Vector3d& q : pairs[p].points) {
      if (!q.allFinite()) continue;
      // Continuous cell coordinates: cell (row, col) spans [col, col + 1) x [row, row + 1).
      const double u = (q.x() - x0) / g, v = (y1 - q.y()) / g;
      if (u >= 0 && v >= 0 && u < w && v < h) ++on_grid;
      if (radius_cells <= 0) {
        if (u < 0 || v < 0 || u >= w || v >= h) continue;
        const std::size_t i = std::size_t(v) * std::size_t(w) + std::size_t(u);
        sum[i] += q.z(), weight[i] += 1.0;
        continue;
      }
      const int c0 = std::max(0, int(std::ceil(u - 0.5 - radius_cells)));
      const int c1 = std::min(w - 1, int(std::floor(u - 0.5 + radius_cells)));
      const int r0 = std::max(0, int(std::ceil(v - 0.5 - radius_cells)));
      const int r1 = std::min(h - 1, int(std::floor(v - 0.5 + radius_cells)));
      for (int r = r0; r <= r1; ++r)
        for (int c = c0; c <= c1; ++c) {
          const double du = c + 0.5 - u, dv = r + 0.5 - v, d2 = du * du + dv * dv;
          if (d2 > radius_cells * radius_cells) continue;
          const double wt = std::exp(-kFusionGaussianFactor * d2);
          const std::size_t i = std::size_t(r) * std::size_t(w) + std::size_t(c);
          sum[i] += wt * q.z(), weight[i] += wt;
        }
    }
    means[p].assign(n, nan);
    std::int64_t cells = 0;
    for (std::size_t i = 0; i < n; ++i)
      if (weight[i] > 0) means[p][i] = float(sum[i] / weight[i]), ++cells;
    st.pair_cells.push_back(cells);
    st.pair_points.push_back(on_grid);
  }

  // Across pairs: the median of the values within agree_m of the pairs' median.
  std::vector<double> values, agreeing;
  for (std::size_t i = 0; i < n; ++i) {
    values.clear();
    for (const auto& m : means)
      if (std::isfinite(m[i])) values.push_back(m[i]);
    if (values.empty()) continue;
    std::vector<double> sorted = values;
    const double med = Median(&sorted);
    agreeing.clear();
    for (double v : values)
      if (std::abs(v - med) <= options.agree_m) agreeing.push_back(v);
    if (int(agreeing.size()) < st.min_pairs_used) {
      ++st.rejected_disagree;
      continue;
    }
    out.count[i] = std::uint8_t(agreeing.size());
    out.grid.dsm.data[i] = float(Median(&agreeing));
  }

  // Small isolated blobs.
  float* z = out.grid.dsm.data.data();
  if (options.min_blob_cells > 1) {
    Components(
        w, h, [&](std::size_t i) { return out.count[i] > 0; },
        [&](std::size_t i, std::size_t j) { return std::abs(z[i] - z[j]) <= options.blob_step_m; },
        [&](const std::vector<std::size_t>& cells) {
          if (int(cells.size()) >= options.min_blob_cells) return;
          for (std::size_t i : cells) z[i] = nan, out.count[i] = 0;
          st.blob_removed_cells += std::int64_t(cells.size());
        });
  }

  // Holes: 8-connected unmeasured cells, each filled from its own rim only (FillDsmHoles' onion peel never
  // crosses a measured cell), so filling a copy and taking back the holes wanted is the same as filling those.
  std::vector<char> small(n, 0), large(n, 0);
  Components(
      w, h, [&](std::size_t i) { return out.count[i] == 0; }, [](std::size_t, std::size_t) { return true; },
      [&](const std::vector<std::size_t>& cells) {
        auto& mark = int(cells.size()) <= options.small_hole_cells ? small : large;
        for (std::size_t i : cells) mark[i] = 1;
      });
  if (options.fill_small_holes || options.fill_large_holes) {
    DsmGrid filled = out.grid;
    FillDsmHoles(&filled);
    for (std::size_t i = 0; i < n; ++i) {
      if (!std::isfinite(filled.dsm.data[i]) || out.count[i] > 0) continue;
      if (small[i] && options.fill_small_holes) z[i] = filled.dsm.data[i], ++st.small_hole_cells;
      if (large[i] && options.fill_large_holes) z[i] = filled.dsm.data[i], ++st.large_hole_cells;
    }
  }

  for (std::size_t i = 0; i < n; ++i) {
    if (out.count[i] > 0) ++st.measured_cells;
    if (!std::isfinite(z[i])) z[i] = kFusedDsmNodata, ++st.unfilled_cells;
  }
  out.grid.nodata = kFusedDsmNodata;
  st.completeness = double(st.measured_cells) / double(st.cells);
  return out;
}

void WriteFusedDsm(const FusedDsm& dsm, const geo::TileFrame& frame, const std::filesystem::path& path,
                   const std::filesystem::path& count_path) {
  const DsmGrid& g = dsm.grid;
  const int w = g.dsm.width, h = g.dsm.height;
  io::Image heights(w, h, 1, kFusedDsmNodata), count(w, h, 1, 0.0f);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      if (g.Valid(r, c)) heights.at(0, r, c) = g.dsm.at(0, r, c) + float(frame.origin().z());
      count.at(0, r, c) = dsm.count[std::size_t(r) * std::size_t(w) + std::size_t(c)];
    }
  io::GeoReference geo{
      {frame.origin().x() + dsm.box.min().x(), g.gsd, 0, frame.origin().y() + dsm.box.max().y(), 0, -g.gsd},
      frame.zone().Epsg(),
      ""};
  io::GeoTiffOptions ho;
  ho.nodata = kFusedDsmNodata;
  ho.georeference = geo;
  io::WriteGeoTiff(path, heights, ho);
  io::GeoTiffOptions co;
  co.type = io::SampleType::kByte;
  co.georeference = geo;
  co.metadata["DESCRIPTION"] = "agreeing stereo pairs per cell; 0 = filled or no data";
  io::WriteGeoTiff(count_path, count, co);
}

}  // namespace satsplat::photogrammetry
