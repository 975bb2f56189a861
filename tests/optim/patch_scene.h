#pragma once
// A 12 m x 12 m patch of surfels with an optional block, four oblique views with sun shadows rendered from the
// truth, and a fast schedule: the trainer tests' scene (tests/optim/trainer_test.cc, trainer_cuda_test.cc).

#include <fmt/format.h>

#include <cmath>
#include <vector>

#include "geo/sun.h"
#include "optim/trainer.h"
#include "splat/image_formation.h"
#include "util/rng.h"

namespace satsplat::optim::testing {

// A 12 m x 12 m patch of surfels facing up, with a 3 m high block in the middle when `block` is set.
inline splat::Surfels<float> Patch(bool block, std::uint64_t seed) {
  constexpr int kSide = 24;
  constexpr double kStep = 0.5;
  splat::Surfels<float> s(kSide * kSide, 3);
  Rng rng(seed);
  for (int j = 0; j < kSide; ++j)
    for (int i = 0; i < kSide; ++i) {
      const int k = j * kSide + i;
      const double x = (i - kSide / 2 + 0.5) * kStep, y = (j - kSide / 2 + 0.5) * kStep;
      const bool in_block = block && std::abs(x) < 2.5 && std::abs(y) < 2.5;
      s.means_in_tile.row(k) << float(x), float(y), float(in_block ? 3.0 : 0.0);
      s.quats.row(k) << 1, 0, 0, 0;
      s.log_scales.row(k).setConstant(float(std::log(0.4)));
      s.opacity_logits(k) = 2.0f;
      const float v = float(0.3 + 0.4 * rng.Uniform(0, 1));
      s.features.row(k) << v, v * 0.9f, v * 0.8f;
    }
  return s;
}

inline splat::AffineCamera View(double az_deg) {
  splat::AffineCamera c;
  const double a = az_deg * M_PI / 180;
  // 2 px/m, a 20 degree oblique look.
  c.W << 2 * std::cos(a), -2 * std::sin(a), 0.35 * std::sin(a), -2 * std::sin(a), -2 * std::cos(a),
      0.35 * std::cos(a);
  c.b << 24, 24;
  c.width = 48;
  c.height = 48;
  return c;
}

inline std::vector<TrainingView> Views(const splat::Surfels<float>& truth) {
  std::vector<TrainingView> views;
  for (int k = 0; k < 4; ++k) {
    TrainingView v;
    v.name = fmt::format("v{}", k);
    v.camera = View(90.0 * k + 10);
    v.sun_dir_in_tile = geo::SunDirection(140.0 + 10 * k, 50.0);
    splat::Radiometry rad;
    rad.ambient = Eigen::Vector3d::Constant(0.4);
    const splat::SunCamera sun = geo::MakeSunCamera(v.camera, v.sun_dir_in_tile);
    v.target = splat::RenderSatelliteView<float>(truth, v.camera, sun.camera, rad, {}).rendered;
    views.push_back(std::move(v));
  }
  return views;
}

inline OptimiseOptions FastOptions() {
  OptimiseOptions o;
  o.iterations = 40;
  o.refine.image_size = 32;
  o.densification.start = 10;
  o.densification.every = 10;
  o.densification.stop = 30;
  return o;
}

}  // namespace satsplat::optim::testing
