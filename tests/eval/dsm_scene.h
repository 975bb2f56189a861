#pragma once
// Synthetic DSMs for the evaluation tests: a continuous height field (gentle terrain, smooth hills and
// flat-roofed buildings with soft edges) sampled at pixel centres, so a ground truth shifted by any offset is
// exact and bilinear resampling of the prediction is accurate to millimetres.

#include <array>
#include <cmath>
#include <functional>
#include <vector>

#include "eval/dsm_metrics.h"

namespace satsplat::eval::testing {

// Height (m) at x east, y north (m) from the upper-left corner of the box (y < 0 inside the box).
inline double SceneHeight(double x, double y) {
  const auto logistic = [](double t) { return 1.0 / (1.0 + std::exp(-t)); };
  // Buildings: axis-aligned rectangles (x0, x1, y0, y1, height) with 0.5 m soft edges.
  constexpr double kEdgeM = 0.5;
  constexpr std::array<std::array<double, 5>, 5> kBuildings{{{6, 18, -20, -8, 12},
                                                             {26, 34, -16, -4, 7},
                                                             {8, 16, -40, -28, 20},
                                                             {30, 46, -44, -30, 9},
                                                             {44, 54, -14, -6, 15}}};
  double h = 30.0 + 0.05 * x - 0.03 * y + 1.5 * std::sin(x / 9.0) * std::cos(y / 11.0);
  for (const auto& b : kBuildings) {
    const double inside = std::min(std::min(x - b[0], b[1] - x), std::min(y - b[2], b[3] - y));
    h += b[4] * logistic(inside / kEdgeM * 4.0);
  }
  return h;
}

// 1 where SceneHeight has a building (inside a rectangle).
inline bool SceneBuilding(double x, double y) {
  constexpr std::array<std::array<double, 4>, 5> kBoxes{
      {{6, 18, -20, -8}, {26, 34, -16, -4}, {8, 16, -40, -28}, {30, 46, -44, -30}, {44, 54, -14, -6}}};
  for (const auto& b : kBoxes) {
    if (x > b[0] && x < b[1] && y > b[2] && y < b[3]) return true;
  }
  return false;
}

// A pair on a width x height box of `pixel_m` pixels: pred = f, gt(x, y) = f(x + dx, y + dy) + dz, so the true
// offset in the convention pred(x + dx, y + dy) + dz = gt(x, y) is `offset_m`.
inline DsmPair MakeScenePair(int width, int height, double pixel_m, std::array<double, 3> offset_m, int margin_px,
                             const std::function<double(double, double)>& f = SceneHeight) {
  DsmPair p;
  p.width = width;
  p.height = height;
  p.pixel_x_m = p.pixel_y_m = pixel_m;
  p.margin_px = margin_px;
  p.gt.resize(static_cast<std::size_t>(width) * height);
  p.building.resize(p.gt.size());
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const double x = (c + 0.5) * pixel_m, y = -(r + 0.5) * pixel_m;
      const std::size_t i = static_cast<std::size_t>(r) * width + c;
      p.gt[i] = static_cast<float>(f(x + offset_m[0], y + offset_m[1]) + offset_m[2]);
      p.building[i] = SceneBuilding(x + offset_m[0], y + offset_m[1]);
    }
  }
  p.pred.resize(static_cast<std::size_t>(p.pred_width()) * p.pred_height());
  for (int r = 0; r < p.pred_height(); ++r) {
    for (int c = 0; c < p.pred_width(); ++c) {
      const double x = (c - margin_px + 0.5) * pixel_m, y = -(r - margin_px + 0.5) * pixel_m;
      p.pred[static_cast<std::size_t>(r) * p.pred_width() + c] = static_cast<float>(f(x, y));
    }
  }
  return p;
}

inline float& PredAt(DsmPair& p, int row, int col) {
  return p.pred[static_cast<std::size_t>(row + p.margin_px) * p.pred_width() + col + p.margin_px];
}

}  // namespace satsplat::eval::testing
