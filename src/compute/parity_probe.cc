#include "compute/parity_probe.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <random>
#include <string>
#include <vector>

namespace satsplat::compute {
namespace {

// printf-style formatting: the probe also builds where fmt is not installed (cluster/gpu_check: the GPU machines).
template <typename... Args>
std::string Printf(const char* format, Args... args) {
  const int n = std::snprintf(nullptr, 0, format, args...);
  std::string s(std::size_t(std::max(n, 0)), '\0');
  std::snprintf(s.data(), s.size() + 1, format, args...);
  return s;
}

// The probe's view: 40 x 36 px (three partial tiles across), about 1 m a pixel, oblique and skewed.
constexpr int kProbeWidth = 40, kProbeHeight = 36;
constexpr int kProbeSurfels = 160;
constexpr int kProbeChannels = 3;
constexpr std::uint64_t kProbeSeed = 0x5a75;

splat::AffineCamera ProbeCamera() {
  splat::AffineCamera cam;
  cam.W << 1.0, 0.07, 0.22, 0.04, -0.98, 0.31;
  cam.b = Eigen::Vector2d(0.5 * kProbeWidth, 0.5 * kProbeHeight);
  cam.width = kProbeWidth;
  cam.height = kProbeHeight;
  return cam;
}

// Surfels over the view and a few pixels beyond it, 1-4 px, at altitudes 0-15 m, unnormalised quaternions.
splat::Surfels<float> ProbeScene(const splat::AffineCamera& cam) {
  std::mt19937_64 rng(kProbeSeed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  Eigen::Matrix3d B;
  B.topRows<2>() = cam.W;
  B.row(2) = Eigen::RowVector3d(0, 0, 1);
  const Eigen::Matrix3d Binv = B.inverse();
  splat::Surfels<float> s(kProbeSurfels, kProbeChannels);
  for (int i = 0; i < kProbeSurfels; ++i) {
    const double col = -4 + uni(rng) * (kProbeWidth + 8), row = -4 + uni(rng) * (kProbeHeight + 8);
    const double z = 15 * uni(rng);
    const Eigen::Vector3d p = Binv * Eigen::Vector3d(col - cam.b.x(), row - cam.b.y(), z);
    s.means_in_tile.row(i) = p.cast<float>().transpose();
    for (int k = 0; k < 4; ++k) s.quats(i, k) = float(gauss(rng) * (0.6 + uni(rng)));
    for (int k = 0; k < 2; ++k) s.log_scales(i, k) = float(-0.2 + 1.4 * uni(rng));
    s.opacity_logits[i] = float(-1.0 + 3.0 * uni(rng));
    for (int c = 0; c < kProbeChannels; ++c) s.features(i, c) = float(uni(rng));
  }
  return s;
}

double RelMaxError(const float* a, const float* b, std::size_t count) {
  double num = 0, den = 0;
  for (std::size_t k = 0; k < count; ++k) {
    num = std::max(num, std::abs(double(a[k]) - double(b[k])));
    den = std::max(den, std::abs(double(b[k])));
  }
  return den > 0 ? num / den : num;
}

// Worst error over the planes both hold; a plane one has and the other lacks fails.
template <typename Planes>
bool ComparePlanes(const Planes& got, const Planes& want, const char* what, double* worst, std::string* failure) {
  const splat::Image<float>* g[] = {&got.features, &got.depth,      &got.alpha,
                                    &got.normal,   &got.distortion, &got.median};
  const splat::Image<float>* w[] = {&want.features, &want.depth,      &want.alpha,
                                    &want.normal,   &want.distortion, &want.median};
  const char* names[] = {"features", "depth", "alpha", "normal", "distortion", "median"};
  for (int k = 0; k < 6; ++k) {
    if (g[k]->data.size() != w[k]->data.size()) {
      *failure =
          Printf("%s '%s' has %zu values, the CPU's %zu", what, names[k], g[k]->data.size(), w[k]->data.size());
      return false;
    }
    *worst = std::max(*worst, RelMaxError(g[k]->data.data(), w[k]->data.data(), w[k]->data.size()));
  }
  return true;
}

}  // namespace

ProbeResult ProbeParity(const splat::RasterBackend& backend) {
  ProbeResult r;
  try {
    const splat::AffineCamera cam = ProbeCamera();
    const splat::Surfels<float> s = ProbeScene(cam);
    for (splat::DepthMeasure m : {splat::DepthMeasure::kViewDepth, splat::DepthMeasure::kAltitude}) {
      splat::RenderOptions cpu;
      cpu.depth = cpu.alpha = cpu.normal = cpu.distortion = cpu.median = true;
      cpu.depth_measure = m;
      // The portable CPU kernels, whose every product and sum is rounded as the device's (built with
      // --fmad=false); the AVX2 ones may fuse multiply-adds (the parity tests compare against these too).
      cpu.kernels = splat::RenderOptions::Kernels::kBaseline;
      splat::RenderOptions dev = cpu;
      dev.backend = &backend;
      splat::RenderState<float> cpu_state, dev_state;
      const auto want = splat::Render(s, cam, cpu, &cpu_state);
      const auto got = splat::Render(s, cam, dev, &dev_state);
      if (!ComparePlanes(got, want, "output", &r.output_error, &r.failure)) return r;
      // Output gradients: a fixed pattern on every output.
      splat::OutputGrads<float> og = want;
      std::mt19937_64 rng(kProbeSeed + 1);
      std::uniform_real_distribution<float> uni(-1.0f, 1.0f);
      for (auto* img : {&og.features, &og.depth, &og.alpha, &og.normal, &og.distortion, &og.median})
        for (float& v : img->data) v = uni(rng);
      splat::Surfels<float> g_cpu(s.size(), s.channels()), g_dev(s.size(), s.channels());
      g_cpu.SetZero();
      g_dev.SetZero();
      Eigen::Vector2d b_cpu = Eigen::Vector2d::Zero(), b_dev = Eigen::Vector2d::Zero();
      splat::RenderBackwardAdd(s, cam, cpu, cpu_state, og, &g_cpu, &b_cpu);
      splat::RenderBackwardAdd(s, cam, dev, dev_state, og, &g_dev, &b_dev);
      const auto err = [](const auto& a, const auto& b) { return RelMaxError(a.data(), b.data(), b.size()); };
      r.grad_error =
          std::max({r.grad_error, err(g_dev.means_in_tile, g_cpu.means_in_tile), err(g_dev.quats, g_cpu.quats),
                    err(g_dev.log_scales, g_cpu.log_scales), err(g_dev.opacity_logits, g_cpu.opacity_logits),
                    err(g_dev.features, g_cpu.features)});
      const double b_scale = std::max(1e-12, b_cpu.cwiseAbs().maxCoeff());
      r.grad_error = std::max(r.grad_error, (b_dev - b_cpu).cwiseAbs().maxCoeff() / b_scale);
    }
  } catch (const std::exception& e) {
    r.failure = std::string("it threw: ") + e.what();
    return r;
  }
  if (r.output_error > kProbeOutputTolerance) {
    r.failure = Printf("outputs differ from the CPU's by %.2e (relative; at most %.0e)", r.output_error,
                       kProbeOutputTolerance);
  } else if (r.grad_error > kProbeGradTolerance) {
    r.failure = Printf("gradients differ from the CPU's by %.2e (relative; at most %.0e)", r.grad_error,
                       kProbeGradTolerance);
  }
  r.passed = r.failure.empty();
  return r;
}

}  // namespace satsplat::compute
