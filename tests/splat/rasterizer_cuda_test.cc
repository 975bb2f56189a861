// The CUDA rasterizer against the CPU one (Render<float>, RenderBackward<float>): every output, every gradient
// and DensifyStats, deterministic mode, partial outputs, empty and off-screen scenes. Each test skips where no
// CUDA device can be used.
#include "splat/rasterizer_cuda.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include "splat/bench.h"
#include "splat/image_formation.h"
#include "splat/rasterizer.h"
#include "splat/sun_camera.h"
#include "splat/test_scenes.h"
#include "test_main.h"

namespace satsplat::splat {
namespace {

using testing::EdgeOnQuat;
using testing::HardScene;
using testing::PointAtPixel;
using testing::RandomScene;
using testing::RelMaxError;
using testing::SceneOptions;
using testing::TestCamera;

// Relative tolerance of the forward outputs against the CPU's (float).
constexpr double kOutputTol = 1e-4;
// Values that may exceed the tolerance: the device's expf / logf differ from glibc's by an ulp or two, so a pixel
// at a threshold (the median's transmittance 0.5, the early stop, the alpha cut) can fall the other way and move
// its value a lot; a wrong kernel moves many. At most this many values of an image or gradient array, and never
// more than kMaxOffFraction of them.
constexpr int kMaxOffValues = 3;
constexpr double kMaxOffFraction = 1e-3;

// Max |a - b| / max |b| over the values of a and b but the kMaxOffValues farthest (within kMaxOffFraction).
template <typename A, typename B>
double RelMaxErrorBut(const A& a, const B& b) {
  std::vector<double> err;
  double scale = 0;
  for (std::size_t k = 0; k < std::size_t(b.size()); ++k) {
    err.push_back(std::abs(double(a[k]) - double(b[k])));
    scale = std::max(scale, std::abs(double(b[k])));
  }
  if (err.empty()) return 0;
  const std::size_t skip =
      std::min<std::size_t>(kMaxOffValues, static_cast<std::size_t>(kMaxOffFraction * double(err.size())));
  std::sort(err.begin(), err.end());
  const double e = err[err.size() - 1 - std::min(skip, err.size() - 1)];
  return scale > 0 ? e / scale : e;
}
// Relative tolerance of the gradients: the device sums a surfel's pixels in another order than the CPU's spans
// (the tolerance the CPU tests give the AVX2 kernels against the portable ones).
constexpr double kGradTol = 2e-4;

RenderOptions AllOutputs(DepthMeasure measure = DepthMeasure::kViewDepth) {
  RenderOptions o;
  o.features = o.depth = o.alpha = o.normal = o.distortion = o.median = true;
  o.depth_measure = measure;
  return o;
}

// The CPU reference: its portable kernels, which round every product and sum as the device does (the device code
// is built without fused multiply-adds; the AVX2 kernels may contract them).
RenderOptions Cpu(RenderOptions o) {
  o.kernels = RenderOptions::Kernels::kBaseline;
  return o;
}

void ExpectSameShape(const Image<float>& a, const Image<float>& b, const std::string& what) {
  EXPECT_EQ(a.channels, b.channels) << what;
  EXPECT_EQ(a.height, b.height) << what;
  EXPECT_EQ(a.width, b.width) << what;
}

// Every output of the device render against the CPU's: the same images requested, values within kOutputTol.
void ExpectOutputsMatch(const RenderOutputs<float>& gpu, const RenderOutputs<float>& cpu,
                        const std::string& what) {
  ExpectSameShape(gpu.features, cpu.features, what + " features");
  ExpectSameShape(gpu.depth, cpu.depth, what + " depth");
  ExpectSameShape(gpu.alpha, cpu.alpha, what + " alpha");
  ExpectSameShape(gpu.normal, cpu.normal, what + " normal");
  ExpectSameShape(gpu.distortion, cpu.distortion, what + " distortion");
  ExpectSameShape(gpu.median, cpu.median, what + " median");
  EXPECT_LT(RelMaxErrorBut(gpu.features.data, cpu.features.data), kOutputTol) << what << " features";
  EXPECT_LT(RelMaxErrorBut(gpu.depth.data, cpu.depth.data), kOutputTol) << what << " depth";
  EXPECT_LT(RelMaxErrorBut(gpu.alpha.data, cpu.alpha.data), kOutputTol) << what << " alpha";
  EXPECT_LT(RelMaxErrorBut(gpu.normal.data, cpu.normal.data), kOutputTol) << what << " normal";
  EXPECT_LT(RelMaxErrorBut(gpu.distortion.data, cpu.distortion.data), kOutputTol) << what << " distortion";
  EXPECT_LT(RelMaxErrorBut(gpu.median.data, cpu.median.data), kOutputTol) << what << " median";
}

// Max |a - b| over max |b| (the absolute error when b is all zero).
template <typename M>
double RelMatrixError(const M& a, const M& b) {
  if (b.size() == 0) return a.size() == 0 ? 0.0 : 1.0;
  const double scale = static_cast<double>(b.cwiseAbs().maxCoeff());
  const double err = static_cast<double>((a - b).cwiseAbs().maxCoeff());
  return scale > 0.0 ? err / scale : err;
}

void ExpectGradsMatch(const RenderGrads<float>& gpu, const RenderGrads<float>& cpu, const std::string& what) {
  ASSERT_EQ(gpu.surfels.size(), cpu.surfels.size()) << what;
  ASSERT_EQ(gpu.surfels.channels(), cpu.surfels.channels()) << what;
  EXPECT_LT(RelMatrixError(gpu.surfels.means_in_tile, cpu.surfels.means_in_tile), kGradTol) << what << " means";
  EXPECT_LT(RelMatrixError(gpu.surfels.quats, cpu.surfels.quats), kGradTol) << what << " quats";
  EXPECT_LT(RelMatrixError(gpu.surfels.log_scales, cpu.surfels.log_scales), kGradTol) << what << " scales";
  EXPECT_LT(RelMatrixError(gpu.surfels.opacity_logits, cpu.surfels.opacity_logits), kGradTol) << what << " logits";
  EXPECT_LT(RelMatrixError(gpu.surfels.features, cpu.surfels.features), kGradTol) << what << " features";
  EXPECT_LT(RelMatrixError(gpu.b, cpu.b), kGradTol) << what << " b";
}

void ExpectGradsBitwiseEqual(const RenderGrads<float>& a, const RenderGrads<float>& b) {
  EXPECT_EQ(a.surfels.means_in_tile, b.surfels.means_in_tile);
  EXPECT_EQ(a.surfels.quats, b.surfels.quats);
  EXPECT_EQ(a.surfels.log_scales, b.surfels.log_scales);
  EXPECT_EQ(a.surfels.opacity_logits, b.surfels.opacity_logits);
  EXPECT_EQ(a.surfels.features, b.surfels.features);
  EXPECT_EQ(a.b, b.b);
}

// Random output gradients on every output that `out` holds.
OutputGrads<float> RandomOutputGrads(const RenderOutputs<float>& out, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> uni(-1.0f, 1.0f);
  const auto random_like = [&](const Image<float>& img) {
    Image<float> g = img;
    for (float& v : g.data) v = uni(rng);
    return g;
  };
  OutputGrads<float> og;
  og.features = random_like(out.features);
  og.depth = random_like(out.depth);
  og.alpha = random_like(out.alpha);
  og.normal = random_like(out.normal);
  og.distortion = random_like(out.distortion);
  og.median = random_like(out.median);
  return og;
}

// Forward and backward on both backends with `options` and random output gradients on every rendered output:
// outputs, gradients and DensifyStats (accumulated over two backward calls) agree.
void ExpectBackendsAgree(const Surfels<float>& s, const AffineCamera& cam, const RenderOptions& options,
                         std::uint64_t seed, const std::string& what) {
  RenderState<float> cpu_state;
  CudaRenderState gpu_state;
  const RenderOutputs<float> cpu = Render(s, cam, Cpu(options), &cpu_state);
  const RenderOutputs<float> gpu = RenderCuda(s, cam, options, &gpu_state);
  ExpectOutputsMatch(gpu, cpu, what);
  const OutputGrads<float> og = RandomOutputGrads(cpu, seed);
  DensifyStats cpu_stats, gpu_stats;
  cpu_stats.Reset(s.size());
  gpu_stats.Reset(s.size());
  RenderGrads<float> cpu_grads, gpu_grads;
  for (int pass = 0; pass < 2; ++pass) {
    RenderBackward(s, cam, Cpu(options), cpu_state, og, &cpu_grads, &cpu_stats);
    RenderBackwardCuda(s, cam, options, gpu_state, og, &gpu_grads, &gpu_stats);
  }
  ExpectGradsMatch(gpu_grads, cpu_grads, what);
  EXPECT_EQ(gpu_stats.visible_count, cpu_stats.visible_count) << what;
  EXPECT_LT(RelMaxError(gpu_stats.grad2d_norm_sum, cpu_stats.grad2d_norm_sum), kGradTol) << what;
}

TEST(RasterizerCuda, ForwardMatchesCpuOnRandomScenes) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  // 45 x 37: not a multiple of 16, so the border tiles are partial.
  const AffineCamera cam = TestCamera(45, 37);
  for (int trial = 0; trial < 3; ++trial) {
    const Surfels<float> s = RandomScene(cam, SceneOptions{}, satsplat::testing::TestSeed() + trial).Cast<float>();
    for (DepthMeasure m : {DepthMeasure::kViewDepth, DepthMeasure::kAltitude}) {
      ExpectOutputsMatch(RenderCuda(s, cam, AllOutputs(m)), Render(s, cam, Cpu(AllOutputs(m))),
                         "trial " + std::to_string(trial));
    }
  }
}

TEST(RasterizerCuda, ForwardMatchesCpuOnHardScene) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(50, 34);
  const Surfels<float> s = HardScene(cam, satsplat::testing::TestSeed()).Cast<float>();
  const RenderOutputs<float> gpu = RenderCuda(s, cam, AllOutputs());
  ExpectOutputsMatch(gpu, Render(s, cam, Cpu(AllOutputs())), "hard scene");
  // The empty right part renders nothing; the deep stack saturates alpha.
  for (int row = 0; row < cam.height; ++row)
    for (int col = 44; col < cam.width; ++col) EXPECT_EQ(gpu.alpha.at(0, row, col), 0.0f);
  EXPECT_GT(gpu.alpha.at(0, 14, 13), 0.99f);
}

// Many exact depth ties (60 surfels on each of 40 centres): the stable sort keeps the CPU's index order.
TEST(RasterizerCuda, TiedDepthsBlendInTheCpuOrder) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(36, 28);
  std::mt19937_64 rng(satsplat::testing::TestSeed() ^ 0x71e5);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const int centres = 40, per_centre = 60, n = centres * per_centre;
  std::vector<Eigen::Vector3d> c(centres);
  for (auto& p : c) p = PointAtPixel(cam, 36.0 * uni(rng), 28.0 * uni(rng), -30.0 + 60.0 * uni(rng));
  Surfels<double> s(n, 3);
  for (int i = 0; i < n; ++i) {
    s.means_in_tile.row(i) = c[std::size_t(i % centres)].transpose();
    s.quats.row(i) << uni(rng) - 0.5, uni(rng) - 0.5, uni(rng) - 0.5, uni(rng) - 0.5;
    s.log_scales(i, 0) = 0.2 + 1.2 * uni(rng);
    s.log_scales(i, 1) = 0.2 + 1.2 * uni(rng);
    s.opacity_logits[i] = -3.0 + 2.0 * uni(rng);
    for (int k = 0; k < 3; ++k) s.features(i, k) = uni(rng);
  }
  const Surfels<float> sf = s.Cast<float>();
  for (DepthMeasure m : {DepthMeasure::kViewDepth, DepthMeasure::kAltitude}) {
    ExpectOutputsMatch(RenderCuda(sf, cam, AllOutputs(m)), Render(sf, cam, Cpu(AllOutputs(m))), "ties");
  }
}

TEST(RasterizerCuda, BackwardMatchesCpuOnRandomScene) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(53, 45);
  for (const int channels : {3, 4}) {
    SceneOptions so;
    so.count = 400;
    so.channels = channels;
    const Surfels<float> s = RandomScene(cam, so, satsplat::testing::TestSeed() + channels).Cast<float>();
    for (const bool deterministic : {true, false}) {
      for (DepthMeasure m : {DepthMeasure::kViewDepth, DepthMeasure::kAltitude}) {
        RenderOptions o = AllOutputs(m);
        o.deterministic = deterministic;
        ExpectBackendsAgree(
            s, cam, o, satsplat::testing::TestSeed() ^ static_cast<std::uint64_t>(channels),
            std::to_string(channels) + " channels, deterministic " + std::to_string(deterministic));
      }
    }
  }
}

TEST(RasterizerCuda, BackwardMatchesCpuOnHardScene) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(50, 34);
  const Surfels<float> s = HardScene(cam, satsplat::testing::TestSeed()).Cast<float>();
  for (const bool deterministic : {true, false}) {
    RenderOptions o = AllOutputs();
    o.deterministic = deterministic;
    ExpectBackendsAgree(s, cam, o, satsplat::testing::TestSeed(),
                        "hard scene, deterministic " + std::to_string(deterministic));
  }
}

TEST(RasterizerCuda, DeterministicModeIsBitwiseReproducible) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(40, 40);
  SceneOptions so;
  so.count = 300;
  const Surfels<float> s = RandomScene(cam, so, satsplat::testing::TestSeed()).Cast<float>();
  const RenderOptions o = AllOutputs();
  CudaRenderState st1, st2;
  const RenderOutputs<float> out = RenderCuda(s, cam, o, &st1);
  RenderCuda(s, cam, o, &st2);
  const OutputGrads<float> og = RandomOutputGrads(out, satsplat::testing::TestSeed());
  RenderGrads<float> g1, g2, g3;
  RenderBackwardCuda(s, cam, o, st1, og, &g1);
  RenderBackwardCuda(s, cam, o, st1, og, &g2);
  RenderBackwardCuda(s, cam, o, st2, og, &g3);  // a second forward's state
  ExpectGradsBitwiseEqual(g1, g2);
  ExpectGradsBitwiseEqual(g1, g3);
  EXPECT_GT(g1.surfels.means_in_tile.cwiseAbs().sum(), 0.0f);
  // The atomic mode agrees up to the order of its sums.
  RenderOptions atomic = o;
  atomic.deterministic = false;
  RenderGrads<float> g4;
  RenderBackwardCuda(s, cam, atomic, st1, og, &g4);
  ExpectGradsMatch(g4, g1, "atomic against deterministic");
}

// Only some outputs: the others stay empty images, and the backward of those requested agrees with the CPU's
// (a render without features, as the sun view's; features alone; the extra outputs without features).
TEST(RasterizerCuda, SomeOutputsOnly) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(37, 29);
  SceneOptions so;
  so.count = 200;
  const Surfels<float> s = RandomScene(cam, so, satsplat::testing::TestSeed()).Cast<float>();
  RenderOptions no_features;
  no_features.features = false;
  no_features.depth = no_features.alpha = true;
  no_features.depth_measure = DepthMeasure::kAltitude;
  RenderOptions features_only;
  RenderOptions extras;
  extras.features = false;
  extras.normal = extras.distortion = extras.median = true;
  int k = 0;
  for (const RenderOptions& o : {no_features, features_only, extras}) {
    const std::string what = "options " + std::to_string(k++);
    const RenderOutputs<float> gpu = RenderCuda(s, cam, o);
    EXPECT_EQ(gpu.features.empty(), !o.features) << what;
    EXPECT_EQ(gpu.depth.empty(), !o.depth) << what;
    EXPECT_EQ(gpu.alpha.empty(), !o.alpha) << what;
    EXPECT_EQ(gpu.normal.empty(), !o.normal) << what;
    EXPECT_EQ(gpu.distortion.empty(), !o.distortion) << what;
    EXPECT_EQ(gpu.median.empty(), !o.median) << what;
    ExpectBackendsAgree(s, cam, o, satsplat::testing::TestSeed() + static_cast<std::uint64_t>(k), what);
  }
  // A feature gradient after a render without features is refused, as on the CPU.
  CudaRenderState st;
  const RenderOutputs<float> out = RenderCuda(s, cam, no_features, &st);
  OutputGrads<float> og;
  og.depth = out.depth;
  og.features = Image<float>(s.channels(), cam.height, cam.width, 1.0f);
  RenderGrads<float> g;
  EXPECT_THROW(RenderBackwardCuda(s, cam, no_features, st, og, &g), std::invalid_argument);
}

TEST(RasterizerCuda, EmptySceneRendersZero) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(20, 17);
  const Surfels<float> s(0, 3);
  CudaRenderState st;
  const RenderOutputs<float> out = RenderCuda(s, cam, AllOutputs(), &st);
  ExpectOutputsMatch(out, Render(s, cam, Cpu(AllOutputs())), "empty");
  for (float v : out.alpha.data) EXPECT_EQ(v, 0.0f);
  for (float v : out.features.data) EXPECT_EQ(v, 0.0f);
  for (float v : out.median.data) EXPECT_EQ(v, 0.0f);
  RenderGrads<float> g;
  RenderBackwardCuda(s, cam, AllOutputs(), st, RandomOutputGrads(out, satsplat::testing::TestSeed()), &g);
  EXPECT_EQ(g.surfels.size(), 0);
  EXPECT_EQ(g.b, Eigen::Vector2d::Zero());
}

// Surfels whose footprints lie wholly outside the image: nothing rendered, no gradient, never visible.
TEST(RasterizerCuda, SurfelsOffScreenRenderNothing) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(32, 24);
  SceneOptions so;
  so.count = 50;
  Surfels<float> s = RandomScene(cam, so, satsplat::testing::TestSeed()).Cast<float>();
  for (int i = 0; i < s.size(); ++i) {
    const double col = i % 2 == 0 ? -200.0 - i : cam.width + 200.0 + i;
    s.means_in_tile.row(i) = PointAtPixel(cam, col, 0.5 * i, 5.0).cast<float>().transpose();
  }
  CudaRenderState st;
  const RenderOutputs<float> out = RenderCuda(s, cam, AllOutputs(), &st);
  ExpectOutputsMatch(out, Render(s, cam, Cpu(AllOutputs())), "off screen");
  for (float v : out.alpha.data) EXPECT_EQ(v, 0.0f);
  DensifyStats stats;
  stats.Reset(s.size());
  RenderGrads<float> g;
  RenderBackwardCuda(s, cam, AllOutputs(), st, RandomOutputGrads(out, satsplat::testing::TestSeed()), &g, &stats);
  EXPECT_EQ(g.surfels.means_in_tile.cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ(g.surfels.opacity_logits.cwiseAbs().maxCoeff(), 0.0f);
  EXPECT_EQ(g.b, Eigen::Vector2d::Zero());
  for (int i = 0; i < s.size(); ++i) {
    EXPECT_EQ(stats.visible_count[static_cast<std::size_t>(i)], 0);
    EXPECT_EQ(stats.grad2d_norm_sum[static_cast<std::size_t>(i)], 0.0);
  }
}

// The memory plan (splat/backend.h) bounds what a forward keeps on the device, for the entries the binning made
// (the CPU's count: the same binning), on a small and a city-sized workload.
TEST(RasterizerCuda, MemoryPlanBoundsTheDeviceState) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  for (const auto& [count, w, h] : {std::tuple{150, 50, 34}, std::tuple{100000, 512, 512}}) {
    const CityScene city = MakeCityScene(count, w, h, satsplat::testing::TestSeed());
    RenderState<float> cpu;
    (void)Render(city.surfels, city.camera, Cpu(AllOutputs()), &cpu);
    CudaRenderState st;
    (void)RenderCuda(city.surfels, city.camera, AllOutputs(), &st);
    const double entries_per_surfel = double(cpu.entries.size()) / count;
    const RenderMemoryPlan plan = PlanRenderMemory(count, city.surfels.channels(), w, h, entries_per_surfel, true);
    EXPECT_GE(plan.forward_bytes, st.DeviceBytes()) << count << " surfels";
    EXPECT_LT(double(plan.forward_bytes), 3.0 * double(st.DeviceBytes())) << "the plan is a bound, not a guess";
  }
}

// CudaBackend(0) through RenderOptions::backend is RenderCuda, and the parity of the CPU's Render holds there.
TEST(RasterizerCuda, TheBackendInterfaceRendersOnTheDevice) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera cam = TestCamera(50, 34);
  const Surfels<float> s = HardScene(cam, satsplat::testing::TestSeed()).Cast<float>();
  RenderOptions o = AllOutputs();
  o.backend = &CudaBackend(0);
  RenderState<float> st;
  const RenderOutputs<float> out = Render(s, cam, o, &st);
  EXPECT_NE(st.device, nullptr);
  EXPECT_EQ(st.backend, &CudaBackend(0));
  ExpectOutputsMatch(out, Render(s, cam, Cpu(AllOutputs())), "backend");
  RenderState<float> cpu_state;
  (void)Render(s, cam, Cpu(AllOutputs()), &cpu_state);
  const OutputGrads<float> og = RandomOutputGrads(out, satsplat::testing::TestSeed());
  RenderGrads<float> dev, cpu;
  dev.surfels.Resize(s.size(), s.channels());
  dev.surfels.SetZero();
  RenderBackwardAdd(s, cam, o, st, og, &dev.surfels, &dev.b);
  RenderBackwardAdd(s, cam, Cpu(AllOutputs()), cpu_state, og, &dev.surfels, &dev.b);  // CPU + device
  RenderBackward(s, cam, Cpu(AllOutputs()), cpu_state, og, &cpu);
  cpu.surfels.means_in_tile *= 2.0f;
  const auto flat = [](const auto& m) { return std::vector<float>(m.data(), m.data() + m.size()); };
  EXPECT_LT(RelMaxError(flat(dev.surfels.means_in_tile), flat(cpu.surfels.means_in_tile)), kGradTol);
  EXPECT_GT(CudaBackend(0).MemoryAvailableBytes(), std::size_t(0));
  EXPECT_THROW(CudaBackend(CudaDeviceCount()), std::runtime_error);
}

// The fraction of values of `a` farther than `tol` x max |b| from `b`'s: a shadow threshold or a median rank that
// float rounding moves changes a few pixels a lot, which a max error cannot tell from a wrong kernel.
template <typename V>
double FractionDiffering(const V& a, const V& b, double tol) {
  double scale = 0;
  for (std::size_t k = 0; k < std::size_t(b.size()); ++k) scale = std::max(scale, std::abs(double(b.data()[k])));
  if (b.size() == 0) return 0;
  std::size_t off = 0;
  for (std::size_t k = 0; k < std::size_t(b.size()); ++k)
    off += std::abs(double(a.data()[k]) - double(b.data()[k])) > tol * scale;
  return double(off) / double(b.size());
}

// The shadowed image formation with both renders on the device (ImageFormationOptions::backend) against the CPU:
// R, V and the sun render, and the surfel gradients of a loss on R and V.
TEST(RasterizerCuda, ImageFormationMatchesCpu) {
  if (!CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const AffineCamera main = TestCamera(64, 48);
  const AffineCamera sun = MakeSunCamera(main, Eigen::Vector3d(0.5, 0.3, 0.81).normalized(), 8);
  SceneOptions so;
  so.count = 400;
  so.channels = 3;
  const Surfels<float> s = RandomScene(main, so, satsplat::testing::TestSeed()).Cast<float>();
  Radiometry rad;
  rad.ambient = Eigen::Vector3d(0.4, 0.45, 0.5);
  ImageFormationOptions cpu_o;
  ImageFormationOptions gpu_o = cpu_o;
  gpu_o.backend = &CudaBackend(0);
  const SatelliteView<float> cpu = RenderSatelliteView(s, main, sun, rad, cpu_o);
  const SatelliteView<float> gpu = RenderSatelliteView(s, main, sun, rad, gpu_o);
  EXPECT_LT(FractionDiffering(gpu.rendered.data, cpu.rendered.data, 1e-3), 0.005);
  EXPECT_LT(FractionDiffering(gpu.visibility.data, cpu.visibility.data, 1e-3), 0.005);
  EXPECT_LT(FractionDiffering(gpu.sun_altitude.data, cpu.sun_altitude.data, 1e-3), 0.005);
  const Image<float> dR = testing::PatternImage(cpu.rendered, 5, 0.1f, -0.2f);
  const Image<float> dV = testing::PatternImage(cpu.visibility, 3, 0.1f, -0.1f);
  SatelliteViewGrads<float> gc, gg;
  RenderSatelliteViewBackward(s, main, sun, rad, cpu_o, cpu, dR, dV, &gc);
  RenderSatelliteViewBackward(s, main, sun, rad, gpu_o, gpu, dR, dV, &gg);
  EXPECT_LT(FractionDiffering(gg.surfels.means_in_tile, gc.surfels.means_in_tile, 1e-3), 0.01);
  EXPECT_LT(FractionDiffering(gg.surfels.features, gc.surfels.features, 1e-3), 0.01);
  EXPECT_LT(FractionDiffering(gg.surfels.opacity_logits, gc.surfels.opacity_logits, 1e-3), 0.01);
  EXPECT_LT((gg.ambient - gc.ambient).cwiseAbs().maxCoeff(),
            1e-3 * std::max(1.0, gc.ambient.cwiseAbs().maxCoeff()));
}

}  // namespace
}  // namespace satsplat::splat
