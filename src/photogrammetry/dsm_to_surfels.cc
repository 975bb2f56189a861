#include "photogrammetry/dsm_to_surfels.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>

#include "util/error.h"
#include "util/rng.h"

namespace satsplat::photogrammetry {
namespace fs = std::filesystem;

namespace {

// A tile box may stick out of the DSM by this much (metres) and still count as covered: DSM extents written
// with a few decimals (DFC2019's DSM.txt) differ from the box by rounding.
constexpr double kCoverToleranceM = 1e-3;
// Geotransform rotation terms with a magnitude below this fraction of the cell size are zero (not rotated).
constexpr double kGeotransformRelTolerance = 1e-9;
// Cell width and height that differ by less than this fraction are equal (square cells; GeoTIFFs store them as
// doubles computed from rounded extents).
constexpr double kSquareCellRelTolerance = 1e-6;
// Cell indices within this fraction of a cell of an integer are that integer (a box edge on a cell edge does
// not pull in the neighbouring cell).
constexpr double kCellSnap = 1e-9;

}  // namespace

bool DsmGrid::Valid(int row, int col) const {
  if (row < 0 || col < 0 || row >= dsm.height || col >= dsm.width) return false;
  const float v = dsm.at(0, row, col);
  return std::isfinite(v) && !(nodata && v == *nodata);
}

Eigen::AlignedBox2d FootprintOf(const DsmGrid& grid) {
  const double h = 0.5 * grid.gsd;
  return Eigen::AlignedBox2d(Eigen::Vector2d(grid.x0 - h, grid.Y(grid.dsm.height - 1) - h),
                             Eigen::Vector2d(grid.X(grid.dsm.width - 1) + h, grid.y0 + h));
}

DsmGrid ReadDsmInTileFrame(const fs::path& path, const geo::TileFrame& frame,
                           const std::optional<Eigen::AlignedBox2d>& box) {
  const std::string name = path.string();
  const io::RasterFile file(path);
  const int epsg = io::ElevationUtmEpsg(file);  // a WGS 84 UTM zone and ellipsoidal heights, or FileError
  const std::optional<io::GeoReference> geo = file.georeference();
  const int frame_epsg = frame.zone().Epsg();
  if (epsg != frame_epsg) {
    FailFile(name, "DSM CRS is EPSG:{}, expected EPSG:{} (the tile frame's UTM zone {})", epsg, frame_epsg,
             frame.zone().Name());
  }
  const auto& gt = geo->geotransform;
  const double cell = std::abs(gt[1]);
  if (!(cell > 0)) FailFile(name, "DSM has a zero cell size");
  if (std::abs(gt[2]) > kGeotransformRelTolerance * cell || std::abs(gt[4]) > kGeotransformRelTolerance * cell) {
    FailFile(name, "DSM grid is rotated (geotransform terms {}, {}), expected north-up", gt[2], gt[4]);
  }
  if (!(gt[1] > 0 && gt[5] < 0)) FailFile(name, "DSM is not north-up (cell size {}, {})", gt[1], gt[5]);
  if (std::abs(gt[1] + gt[5]) > kSquareCellRelTolerance * cell) {
    FailFile(name, "DSM cells are not square ({} x {} m)", gt[1], -gt[5]);
  }

  const Eigen::Vector3d& origin = frame.origin();
  DsmGrid grid;
  grid.gsd = gt[1];
  grid.x0 = gt[0] + 0.5 * gt[1] - origin.x();
  grid.y0 = gt[3] + 0.5 * gt[5] - origin.y();
  if (const auto nd = file.nodata()) grid.nodata = static_cast<float>(*nd);
  if (box && box->isEmpty()) FailFile(name, "the requested tile box is empty");
  // The window of cells to read: all of them, or those that intersect the box (a city DSM is read only where
  // the tile lies).
  int c0 = 0, r0 = 0, c1 = file.width() - 1, r1 = file.height() - 1;
  if (box) {
    const Eigen::AlignedBox2d footprint(
        Eigen::Vector2d(gt[0] - origin.x(), gt[3] + gt[5] * file.height() - origin.y()),
        Eigen::Vector2d(gt[0] + gt[1] * file.width() - origin.x(), gt[3] - origin.y()));
    const Eigen::Vector2d slack = Eigen::Vector2d::Constant(kCoverToleranceM);
    if (!Eigen::AlignedBox2d(footprint.min() - slack, footprint.max() + slack).contains(*box)) {
      FailFile(
          name,
          "DSM covers x [{:.3f}, {:.3f}] y [{:.3f}, {:.3f}] m of the tile frame, which does not contain the tile "
          "box x [{:.3f}, {:.3f}] y [{:.3f}, {:.3f}] m",
          footprint.min().x(), footprint.max().x(), footprint.min().y(), footprint.max().y(), box->min().x(),
          box->max().x(), box->min().y(), box->max().y());
    }
    const double left = footprint.min().x(), top = footprint.max().y();
    const auto lo = [](double v) { return static_cast<int>(std::floor(v + kCellSnap)); };
    const auto hi = [](double v) { return static_cast<int>(std::ceil(v - kCellSnap)) - 1; };
    c0 = std::clamp(lo((box->min().x() - left) / grid.gsd), 0, file.width() - 1);
    c1 = std::clamp(hi((box->max().x() - left) / grid.gsd), c0, file.width() - 1);
    r0 = std::clamp(lo((top - box->max().y()) / grid.gsd), 0, file.height() - 1);
    r1 = std::clamp(hi((top - box->min().y()) / grid.gsd), r0, file.height() - 1);
  }
  grid.x0 += c0 * grid.gsd;
  grid.y0 -= r0 * grid.gsd;
  grid.dsm = file.ReadWindow(c0, r0, c1 - c0 + 1, r1 - r0 + 1, {1});
  for (int r = 0; r < grid.dsm.height; ++r) {
    for (int c = 0; c < grid.dsm.width; ++c) {
      if (grid.Valid(r, c)) grid.dsm.at(0, r, c) = static_cast<float>(grid.dsm.at(0, r, c) - origin.z());
    }
  }
  return grid;
}

void DsmToSurfelsOptions::Check() const {
  SATSPLAT_CHECK(samples_per_flat_cell > 0 && std::isfinite(samples_per_flat_cell),
                 "samples_per_flat_cell must be positive, is {}", samples_per_flat_cell);
  SATSPLAT_CHECK(max_samples_per_cell >= 1, "max_samples_per_cell must be at least 1, is {}",
                 max_samples_per_cell);
  SATSPLAT_CHECK(scale_per_spacing > 0 && std::isfinite(scale_per_spacing),
                 "scale_per_spacing must be positive, is {}", scale_per_spacing);
  SATSPLAT_CHECK(initial_opacity > 0 && initial_opacity < 1, "initial_opacity must lie in (0, 1), is {}",
                 initial_opacity);
  SATSPLAT_CHECK(std::isfinite(initial_albedo), "initial_albedo must be finite");
  SATSPLAT_CHECK(channels >= 1, "channels must be at least 1, is {}", channels);
}

namespace {

// dz per metre along one axis by central differences between the valid neighbours (one-sided when only one is
// valid, zero when neither is).
double Slope(const DsmGrid& g, int row, int col, int drow_minus, int dcol_minus, int drow_plus, int dcol_plus) {
  const bool has_minus = g.Valid(row + drow_minus, col + dcol_minus);
  const bool has_plus = g.Valid(row + drow_plus, col + dcol_plus);
  const double z = g.dsm.at(0, row, col);
  const double z_minus = has_minus ? g.dsm.at(0, row + drow_minus, col + dcol_minus) : z;
  const double z_plus = has_plus ? g.dsm.at(0, row + drow_plus, col + dcol_plus) : z;
  const int steps = int(has_minus) + int(has_plus);
  return steps == 0 ? 0.0 : (z_plus - z_minus) / (steps * g.gsd);
}

// Height change from the cell centre to its neighbour at (row + drow, col + dcol); 0 when that one is invalid.
double Step(const DsmGrid& g, int row, int col, int drow, int dcol) {
  if (!g.Valid(row + drow, col + dcol)) return 0.0;
  return double(g.dsm.at(0, row + drow, col + dcol)) - double(g.dsm.at(0, row, col));
}

}  // namespace

DsmCellGeometry CellGeometry(const DsmGrid& grid, int row, int col) {
  DsmCellGeometry out;
  // +x is the next column; +y is north, the previous row.
  const double dzdx = Slope(grid, row, col, 0, -1, 0, +1);
  const double dzdy = Slope(grid, row, col, +1, 0, -1, 0);
  out.dx = Eigen::Vector3d(grid.gsd, 0, dzdx * grid.gsd);
  out.dy = Eigen::Vector3d(0, grid.gsd, dzdy * grid.gsd);
  const Eigen::Vector3d cross = out.dx.cross(out.dy);  // (-dzdx, -dzdy, 1) gsd^2: z > 0 always
  out.area = cross.norm();
  out.normal = cross / out.area;
  return out;
}

int FillDsmHoles(DsmGrid* grid) {
  const int w = grid->dsm.width, h = grid->dsm.height;
  const std::size_t cells = std::size_t(w) * std::size_t(h);
  std::vector<char> valid(cells), queued(cells, 0);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) valid[std::size_t(r) * w + c] = grid->Valid(r, c) ? 1 : 0;
  const auto for_neighbours = [&](std::size_t i, auto&& f) {
    const int r = int(i / std::size_t(w)), c = int(i % std::size_t(w));
    for (int dr = -1; dr <= 1; ++dr)
      for (int dc = -1; dc <= 1; ++dc) {
        const int rr = r + dr, cc = c + dc;
        if ((dr != 0 || dc != 0) && rr >= 0 && rr < h && cc >= 0 && cc < w) f(std::size_t(rr) * w + cc);
      }
  };
  // The first round: invalid cells touching a valid one. Each later round is the invalid neighbours of the cells
  // the round before filled, so every cell is visited a bounded number of times (large nodata areas such as
  // water stay linear in the grid's size).
  std::vector<std::size_t> round;
  for (std::size_t i = 0; i < cells; ++i) {
    if (valid[i]) continue;
    bool touches = false;
    for_neighbours(i, [&](std::size_t j) { touches = touches || valid[j]; });
    if (touches) round.push_back(i), queued[i] = 1;
  }
  if (round.empty()) return 0;  // nothing to fill, or nothing to fill from
  int filled = 0;
  std::vector<float> values;
  std::vector<std::size_t> next;
  while (!round.empty()) {
    values.clear();
    for (std::size_t i : round) {
      double sum = 0;
      int n = 0;
      for_neighbours(i, [&](std::size_t j) {
        if (valid[j]) sum += grid->dsm.data[j], ++n;
      });
      values.push_back(float(sum / n));  // n > 0: a queued cell touches a valid one
    }
    next.clear();
    for (std::size_t k = 0; k < round.size(); ++k) {
      grid->dsm.data[round[k]] = values[k];
      valid[round[k]] = 1;
    }
    for (std::size_t i : round)
      for_neighbours(i, [&](std::size_t j) {
        if (!valid[j] && !queued[j]) next.push_back(j), queued[j] = 1;
      });
    filled += int(round.size());
    round.swap(next);
  }
  return filled;
}

splat::Surfels<float> DsmToSurfels(const DsmGrid& grid, const DsmToSurfelsOptions& options) {
  options.Check();
  SATSPLAT_CHECK(grid.gsd > 0, "DSM cell size must be positive, is {}", grid.gsd);
  SATSPLAT_CHECK(grid.dsm.bands >= 1 || grid.dsm.width * grid.dsm.height == 0, "DSM image has no band");
  Rng rng(options.seed);
  const double flat_area = grid.gsd * grid.gsd;
  const float opacity_logit =
      static_cast<float>(std::log(options.initial_opacity / (1 - options.initial_opacity)));

  struct Sample {
    Eigen::Vector3f mean;
    Eigen::Vector4f quat;
    float log_scale;
  };
  std::vector<Sample> samples;
  samples.reserve(static_cast<std::size_t>(grid.dsm.width) * grid.dsm.height);
  for (int row = 0; row < grid.dsm.height; ++row) {
    for (int col = 0; col < grid.dsm.width; ++col) {
      if (!grid.Valid(row, col)) continue;
      const DsmCellGeometry g = CellGeometry(grid, row, col);
      const double expected =
          std::min<double>(options.max_samples_per_cell, options.samples_per_flat_cell * g.area / flat_area);
      // Stochastic rounding: the expected count is exactly `expected`, so the sampling density follows a.
      const double whole = std::floor(expected);
      int n = static_cast<int>(whole) + (rng.Uniform(0, 1) < expected - whole ? 1 : 0);
      n = std::min(n, options.max_samples_per_cell);
      if (n == 0) continue;

      // Rotation R = [t_u t_v n]: t_u along the x tangent, t_v completes the right-handed frame.
      Eigen::Matrix3d rot;
      rot.col(0) = g.dx.normalized();
      rot.col(2) = g.normal;
      rot.col(1) = g.normal.cross(rot.col(0));
      Eigen::Quaterniond q(rot);
      if (q.w() < 0) q.coeffs() *= -1;
      const Eigen::Vector4f quat(float(q.w()), float(q.x()), float(q.y()), float(q.z()));
      const float log_scale = static_cast<float>(std::log(options.scale_per_spacing * std::sqrt(g.area / n)));

      const double z = grid.dsm.at(0, row, col);
      const double step_east = Step(grid, row, col, 0, +1), step_west = Step(grid, row, col, 0, -1);
      const double step_north = Step(grid, row, col, -1, 0), step_south = Step(grid, row, col, +1, 0);
      // The piecewise-linear surface has one plane per quadrant of the cell (towards the east or west and the
      // north or south neighbour); pick a quadrant in proportion to its area, as the cells are picked, so that
      // the samples of a cell at the foot or top of a wall land on the wall half rather than on the flat half.
      std::array<double, 4> quadrant_area{};
      for (int qd = 0; qd < 4; ++qd) {
        const double sx = (qd & 1 ? step_east : step_west) / grid.gsd;
        const double sy = (qd & 2 ? step_north : step_south) / grid.gsd;
        quadrant_area[static_cast<std::size_t>(qd)] = std::sqrt(1 + sx * sx + sy * sy);
      }
      std::discrete_distribution<int> pick_quadrant(quadrant_area.begin(), quadrant_area.end());
      for (int k = 0; k < n; ++k) {
        const int qd = pick_quadrant(rng.engine());
        const double u = (qd & 1 ? 1 : -1) * rng.Uniform(0, 0.5);  // cell units along +x
        const double v = (qd & 2 ? 1 : -1) * rng.Uniform(0, 0.5);  // cell units along +y
        const double height =
            z + std::abs(u) * (u >= 0 ? step_east : step_west) + std::abs(v) * (v >= 0 ? step_north : step_south);
        samples.push_back(
            {Eigen::Vector3f(float(grid.X(col) + u * grid.gsd), float(grid.Y(row) + v * grid.gsd), float(height)),
             quat, log_scale});
      }
    }
  }

  splat::Surfels<float> out(static_cast<int>(samples.size()), options.channels);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const auto r = static_cast<Eigen::Index>(i);
    out.means_in_tile.row(r) = samples[i].mean.transpose();
    out.quats.row(r) = samples[i].quat.transpose();
    out.log_scales.row(r).setConstant(samples[i].log_scale);
    out.opacity_logits(r) = opacity_logit;
  }
  out.features.setConstant(static_cast<float>(options.initial_albedo));
  return out;
}

void GroundCandidateOptions::Check() const {
  SATSPLAT_CHECK(window_m > 0, "ground candidates: the window must be > 0 m, is {}", window_m);
  SATSPLAT_CHECK(ground_quantile >= 0 && ground_quantile <= 1,
                 "ground candidates: the quantile must be in [0, 1]");
  SATSPLAT_CHECK(ground_band_m >= 0, "ground candidates: the band must be >= 0 m");
  SATSPLAT_CHECK(min_slope_deg >= 0 && min_slope_deg < 90, "ground candidates: the slope must be in [0, 90) deg");
  SATSPLAT_CHECK(min_height_m >= 0, "ground candidates: the height must be >= 0 m");
  SATSPLAT_CHECK(opacity > 0 && opacity < 1, "ground candidates: the opacity must be in (0, 1)");
  SATSPLAT_CHECK(scale_per_spacing > 0, "ground candidates: the scale must be > 0");
  SATSPLAT_CHECK(channels > 0, "ground candidates: need at least one feature channel");
}

double LocalGroundLevel(const DsmGrid& grid, int row, int col, const GroundCandidateOptions& options) {
  const int half = std::max(1, int(std::lround(0.5 * options.window_m / grid.gsd)));
  std::vector<float> z;
  z.reserve(std::size_t(2 * half + 1) * std::size_t(2 * half + 1));
  for (int r = std::max(0, row - half); r <= std::min(grid.dsm.height - 1, row + half); ++r)
    for (int c = std::max(0, col - half); c <= std::min(grid.dsm.width - 1, col + half); ++c)
      if (grid.Valid(r, c)) z.push_back(grid.dsm.at(0, r, c));
  if (z.empty()) return grid.dsm.at(0, row, col);
  auto q = z.begin() + std::ptrdiff_t(std::lround(options.ground_quantile * double(z.size() - 1)));
  std::nth_element(z.begin(), q, z.end());
  const float limit = float(*q + options.ground_band_m);
  // After nth_element everything before q is <= *q: the band's members are q's left side plus those right of it
  // within the limit.
  const auto end = std::partition(q, z.end(), [&](float v) { return v <= limit; });
  auto mid = z.begin() + (end - z.begin()) / 2;
  std::nth_element(z.begin(), mid, end);
  return *mid;
}

long CellIndexAt(const DsmGrid& grid, double x, double y) {
  const long col = std::lround((x - grid.x0) / grid.gsd), row = std::lround((grid.y0 - y) / grid.gsd);
  if (col < 0 || row < 0 || col >= grid.dsm.width || row >= grid.dsm.height) return -1;
  return row * grid.dsm.width + col;
}

GroundCandidateSet GroundCandidates(const DsmGrid& grid, const GroundCandidateOptions& options) {
  options.Check();
  SATSPLAT_CHECK(grid.gsd > 0, "DSM cell size must be positive, is {}", grid.gsd);
  const double min_normal_z = std::cos(options.min_slope_deg * M_PI / 180);
  GroundCandidateSet set;
  set.cells.assign(std::size_t(grid.dsm.width) * std::size_t(grid.dsm.height), 0);
  std::vector<Eigen::Vector3f> at;
  for (int row = 0; row < grid.dsm.height; ++row)
    for (int col = 0; col < grid.dsm.width; ++col) {
      if (!grid.Valid(row, col) || CellGeometry(grid, row, col).normal.z() > min_normal_z) continue;
      const double ground = LocalGroundLevel(grid, row, col, options);
      if (double(grid.dsm.at(0, row, col)) - ground < options.min_height_m) continue;
      at.emplace_back(float(grid.X(col)), float(grid.Y(row)), float(ground));
      set.cells[std::size_t(row) * std::size_t(grid.dsm.width) + std::size_t(col)] = 1;
    }
  set.surfels = splat::Surfels<float>(int(at.size()), options.channels);
  splat::Surfels<float>& out = set.surfels;
  const float logit = float(std::log(options.opacity / (1 - options.opacity)));
  const float log_scale = float(std::log(options.scale_per_spacing * grid.gsd));
  for (std::size_t i = 0; i < at.size(); ++i) {
    const auto r = Eigen::Index(i);
    out.means_in_tile.row(r) = at[i].transpose();
    out.quats.row(r) = Eigen::RowVector4f(1, 0, 0, 0);  // identity: the surfel lies flat, normal up
    out.log_scales.row(r).setConstant(log_scale);
    out.opacity_logits(r) = logit;
  }
  out.features.setConstant(float(options.albedo));
  return set;
}

}  // namespace satsplat::photogrammetry
