#pragma once
// Small surfel scenes for the render suites: a flat textured plane, optionally with a raised block that casts a
// shadow.

#include <cmath>

#include "splat/surfels.h"

namespace satsplat::testing {

// Surfels on a 0.5 m grid over [-half, half]^2 at z = 0, normals up, opaque, each with a colour from a
// checker of 2 m squares and a per-surfel ripple; with `block`, a 3 x 3 m roof at z = 4 m over (2, 2).
inline splat::Surfels<float> TexturedPlane(double half = 8.0, bool block = false) {
  constexpr double kStep = 0.5;
  const int n = int(std::lround(2 * half / kStep));
  const int roof = block ? 7 * 7 : 0;
  splat::Surfels<float> s(n * n + roof, 3);
  int i = 0;
  auto add = [&](double x, double y, double z, float r, float g, float b) {
    s.means_in_tile.row(i) << float(x), float(y), float(z);
    s.quats.row(i) << 1, 0, 0, 0;
    s.log_scales.row(i) << float(std::log(0.35)), float(std::log(0.35));
    s.opacity_logits(i) = 4.0f;
    s.features.row(i) << r, g, b;
    ++i;
  };
  for (int iy = 0; iy < n; ++iy)
    for (int ix = 0; ix < n; ++ix) {
      const double x = -half + (ix + 0.5) * kStep, y = -half + (iy + 0.5) * kStep;
      const bool dark = (int(std::floor(x / 2)) + int(std::floor(y / 2))) % 2 == 0;
      const float ripple = 0.1f * float(std::sin(1.3 * ix + 0.7 * iy));
      add(x, y, 0, dark ? 0.2f + ripple : 0.7f, 0.5f + ripple, dark ? 0.6f : 0.3f - ripple);
    }
  for (int iy = 0; iy < 7 && block; ++iy)
    for (int ix = 0; ix < 7; ++ix) add(0.5 + 0.5 * ix, 0.5 + 0.5 * iy, 4.0, 0.9f, 0.9f, 0.9f);
  return s;
}

}  // namespace satsplat::testing
