#include "synth/heightfield.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "util/error.h"

namespace satsplat::synth {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Slab intersection of a 2D ray with the box [lo, hi]; returns (t_enter, t_exit), empty when t_exit < t_enter.
std::pair<double, double> ClipToBox(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double xlo, double ylo,
                                    double xhi, double yhi) {
  double t0 = -kInf, t1 = kInf;
  const double lo[2] = {xlo, ylo}, hi[2] = {xhi, yhi};
  for (int a = 0; a < 2; ++a) {
    if (std::abs(d[a]) < 1e-300) {
      if (o[a] < lo[a] || o[a] >= hi[a]) return {1, 0};
      continue;
    }
    double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return {t0, t1};
}

// Walks the cells of a regular grid (cell size `size`, origin x0, y0, n cells per axis) that the ray crosses
// between t_begin and t_end, calling visit(ix, iy, t_enter, t_exit, entered_axis) until it returns true.
// entered_axis is 0 or 1 for the axis whose boundary the ray crossed to enter, -1 for the first cell.
template <typename Visit>
bool WalkGrid(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double t_begin, double t_end, double x0,
              double y0, double size, int nx, int ny, Visit&& visit) {
  if (!(t_end > t_begin)) return false;
  const Eigen::Vector3d p = o + d * t_begin;
  int ix = std::clamp(static_cast<int>(std::floor((p.x() - x0) / size)), 0, nx - 1);
  int iy = std::clamp(static_cast<int>(std::floor((p.y() - y0) / size)), 0, ny - 1);
  const int step_x = d.x() > 0 ? 1 : -1, step_y = d.y() > 0 ? 1 : -1;
  const double dtx = std::abs(d.x()) > 1e-300 ? size / std::abs(d.x()) : kInf;
  const double dty = std::abs(d.y()) > 1e-300 ? size / std::abs(d.y()) : kInf;
  double tx = std::abs(d.x()) > 1e-300 ? (x0 + (ix + (step_x > 0 ? 1 : 0)) * size - o.x()) / d.x() : kInf;
  double ty = std::abs(d.y()) > 1e-300 ? (y0 + (iy + (step_y > 0 ? 1 : 0)) * size - o.y()) / d.y() : kInf;
  double t = t_begin;
  int axis = -1;
  while (t < t_end) {
    const double t_next = std::min({tx, ty, t_end});
    if (visit(ix, iy, t, t_next, axis)) return true;
    if (tx <= ty) {
      ix += step_x;
      t = tx;
      tx += dtx;
      axis = 0;
    } else {
      iy += step_y;
      t = ty;
      ty += dty;
      axis = 1;
    }
    if (ix < 0 || iy < 0 || ix >= nx || iy >= ny) break;
  }
  return false;
}

}  // namespace

Heightfield::Heightfield(int nx, int ny, double x0, double y0, double cell, float fill, float outside_height)
    : nx_(nx),
      ny_(ny),
      x0_(x0),
      y0_(y0),
      cell_(cell),
      outside_(outside_height),
      h_(static_cast<std::size_t>(nx) * ny, fill) {
  SATSPLAT_CHECK(nx > 0 && ny > 0 && cell > 0, "bad heightfield size {}x{} cell {}", nx, ny, cell);
  Finalize();
}

std::int64_t Heightfield::CellIndex(double x, double y) const {
  const double fx = std::floor((x - x0_) / cell_), fy = std::floor((y - y0_) / cell_);
  if (fx < 0 || fy < 0 || fx >= nx_ || fy >= ny_) return -1;
  return static_cast<std::int64_t>(fy) * nx_ + static_cast<std::int64_t>(fx);
}

float Heightfield::HeightAt(double x, double y) const {
  const std::int64_t c = CellIndex(x, y);
  return c < 0 ? outside_ : h_[static_cast<std::size_t>(c)];
}

void Heightfield::Finalize() {
  bx_ = (nx_ + kBlock - 1) / kBlock;
  by_ = (ny_ + kBlock - 1) / kBlock;
  block_max_.assign(static_cast<std::size_t>(bx_) * by_, -std::numeric_limits<float>::infinity());
  max_h_ = outside_;
  min_h_ = outside_;
  for (int iy = 0; iy < ny_; ++iy) {
    for (int ix = 0; ix < nx_; ++ix) {
      const float v = at(ix, iy);
      float& m = block_max_[static_cast<std::size_t>(iy / kBlock) * bx_ + ix / kBlock];
      m = std::max(m, v);
      max_h_ = std::max(max_h_, v);
      min_h_ = std::min(min_h_, v);
    }
  }
}

std::optional<Heightfield::Hit> Heightfield::Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const {
  SATSPLAT_CHECK(d.z() < 0, "Intersect needs a descending ray");
  const double x1 = x0_ + nx_ * cell_, y1 = y0_ + ny_ * cell_;
  auto [ta, tb] = ClipToBox(o, d, x0_, y0_, x1, y1);
  const double t_top = (double(max_h_) + 1e-6 - o.z()) / d.z();  // the ray is below every top after this
  const double t_floor = (double(min_h_) - 1e-6 - o.z()) / d.z();
  ta = std::max({ta, 0.0, std::min(t_top, t_floor)});
  tb = std::min(tb, t_floor);
  Hit hit;
  bool found = false;
  const double block = kBlock * cell_;
  WalkGrid(o, d, ta, tb, x0_, y0_, block, bx_, by_, [&](int bix, int biy, double t0, double t1, int) {
    const float bm = block_max_[static_cast<std::size_t>(biy) * bx_ + bix];
    if (o.z() + t1 * d.z() > bm) return false;  // the ray's lowest point over the block is above it
    const double cx0 = x0_ + bix * block, cy0 = y0_ + biy * block;
    const int cnx = std::min(kBlock, nx_ - bix * kBlock), cny = std::min(kBlock, ny_ - biy * kBlock);
    return WalkGrid(o, d, t0, t1, cx0, cy0, cell_, cnx, cny, [&](int lx, int ly, double c0, double c1, int axis) {
      const int ix = bix * kBlock + lx, iy = biy * kBlock + ly;
      const double h = at(ix, iy);
      const double z0 = o.z() + c0 * d.z(), z1 = o.z() + c1 * d.z();
      (void)axis;
      if (z0 <= h) {  // entered the column through its side
        hit.t = c0;
        hit.wall = true;
      } else if (z1 <= h) {
        hit.t = std::max(c0, (h - o.z()) / d.z());
        hit.wall = false;
      } else {
        return false;
      }
      hit.cell = static_cast<std::int64_t>(iy) * nx_ + ix;
      found = true;
      return true;
    });
  });
  if (!found) {
    // Beyond the grid: the plane at the outside height.
    hit.t = (double(outside_) - o.z()) / d.z();
    hit.wall = false;
    hit.cell = -1;
    if (hit.t < 0) return std::nullopt;
  }
  hit.point = o + hit.t * d;
  if (!hit.wall && hit.cell >= 0) hit.point.z() = h_[static_cast<std::size_t>(hit.cell)];
  return hit;
}

bool Heightfield::Occluded(const Eigen::Vector3d& p, const Eigen::Vector3d& s) const {
  SATSPLAT_CHECK(s.z() > 0, "Occluded needs an ascending ray");
  constexpr double kStartOffset = 1e-4;  // metres along s, off the surface the point lies on
  const Eigen::Vector3d o = p + kStartOffset * s;
  const double x1 = x0_ + nx_ * cell_, y1 = y0_ + ny_ * cell_;
  auto [ta, tb] = ClipToBox(o, s, x0_, y0_, x1, y1);
  ta = std::max(ta, 0.0);
  tb = std::min(tb, (double(max_h_) - o.z()) / s.z());
  const double block = kBlock * cell_;
  return WalkGrid(o, s, ta, tb, x0_, y0_, block, bx_, by_, [&](int bix, int biy, double t0, double t1, int) {
    const float bm = block_max_[static_cast<std::size_t>(biy) * bx_ + bix];
    if (o.z() + t0 * s.z() > bm - kShadowToleranceM) return false;  // lowest point over the block is above it
    const double cx0 = x0_ + bix * block, cy0 = y0_ + biy * block;
    const int cnx = std::min(kBlock, nx_ - bix * kBlock), cny = std::min(kBlock, ny_ - biy * kBlock);
    return WalkGrid(o, s, t0, t1, cx0, cy0, cell_, cnx, cny, [&](int lx, int ly, double c0, double, int) {
      return o.z() + c0 * s.z() < at(bix * kBlock + lx, biy * kBlock + ly) - kShadowToleranceM;
    });
  });
}

}  // namespace satsplat::synth
