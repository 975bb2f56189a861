#pragma once
// A 2.5D surface for ray casting: square cells, each a flat-topped column of its height, so walls are exact
// vertical faces between cells. Rays march with a two-level DDA (coarse blocks with their maximum height, then
// cells), which makes the intersection exact and fast.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <vector>

namespace satsplat::synth {

class Heightfield {
 public:
  // nx x ny cells of `cell` metres; cell (ix, iy) covers [x0 + ix cell, x0 + (ix + 1) cell) in x and likewise
  // in y (y grows northwards). Heights outside the grid are `outside_height`.
  Heightfield(int nx, int ny, double x0, double y0, double cell, float fill, float outside_height);

  int nx() const { return nx_; }
  int ny() const { return ny_; }
  double x0() const { return x0_; }
  double y0() const { return y0_; }
  double cell() const { return cell_; }
  float& at(int ix, int iy) { return h_[static_cast<std::size_t>(iy) * nx_ + ix]; }
  float at(int ix, int iy) const { return h_[static_cast<std::size_t>(iy) * nx_ + ix]; }
  // Height at a point (the column containing it).
  float HeightAt(double x, double y) const;
  // Cell index of a point, or -1 outside.
  std::int64_t CellIndex(double x, double y) const;

  // Rebuilds the coarse maxima; call after editing heights.
  void Finalize();

  struct Hit {
    double t = 0;
    Eigen::Vector3d point;
    bool wall = false;       // hit a vertical face (else a cell top, or the outside plane)
    std::int64_t cell = -1;  // the cell whose column was hit (-1: outside plane)
  };
  // First intersection of the ray o + t d (t >= 0, d.z < 0). The ray must start above the highest column.
  std::optional<Hit> Intersect(const Eigen::Vector3d& o, const Eigen::Vector3d& d) const;
  // Whether the ray from p towards direction s (s.z > 0) passes more than kShadowToleranceM below the top of
  // any column. The columns are stairs of a smooth surface: without the tolerance, the millimetre risers of
  // gentle terrain and the few-centimetre risers of gabled roofs would shadow slopes that the sun lights.
  static constexpr double kShadowToleranceM = 0.1;
  bool Occluded(const Eigen::Vector3d& p, const Eigen::Vector3d& s) const;

  float max_height() const { return max_h_; }
  float min_height() const { return min_h_; }

 private:
  int nx_, ny_;
  double x0_, y0_, cell_;
  float outside_;
  std::vector<float> h_;
  static constexpr int kBlock = 8;  // cells per coarse block side
  int bx_ = 0, by_ = 0;
  std::vector<float> block_max_;
  float max_h_ = 0, min_h_ = 0;
};

}  // namespace satsplat::synth
