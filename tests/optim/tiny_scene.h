#pragma once
// A tiny scene for trainer tests that need only a few cheap steps: a 6 x 6 grid of flat surfels 1 m apart and
// one nadir view of 24 x 24 pixels (2 px/m) whose target is the truth's albedo (no shadows).

#include <cmath>

#include "optim/trainer.h"
#include "splat/rasterizer.h"

namespace satsplat::optim::tiny {

inline constexpr int kTinySide = 6;

inline splat::Surfels<float> TinySurfels() {
  splat::Surfels<float> s(kTinySide * kTinySide, 3);
  for (int k = 0; k < s.size(); ++k) {
    s.means_in_tile.row(k) << float(k % kTinySide) - 2.5f, float(k / kTinySide) - 2.5f, 0.0f;
    s.quats.row(k) << 1, 0, 0, 0;
    s.log_scales.row(k).setConstant(float(std::log(0.6)));
    s.opacity_logits(k) = 2.0f;
    s.features.row(k) << 0.5f, 0.4f, 0.3f;
  }
  return s;
}

inline TrainingView TinyView() {
  splat::Surfels<float> truth = TinySurfels();
  truth.features.col(0).array() += 0.2f;
  TrainingView v;
  v.name = "nadir";
  v.camera.W << 2, 0, 0, 0, -2, 0;  // north up
  v.camera.b << 12, 12;
  v.camera.width = v.camera.height = 24;
  v.target = splat::Render<float>(truth, v.camera, splat::RenderOptions{}).features;
  return v;
}

inline OptimiseOptions TinyOptions() {
  OptimiseOptions o;
  o.iterations = 3;
  o.shadows = false;
  o.multiscale = false;
  return o;
}

}  // namespace satsplat::optim::tiny
