#pragma once
// Fixed, seeded rasterizer workloads and their timing: the library side of `satsplat bench raster` and of the
// Google Benchmark binary tests/splat/raster_benchmark.cc.
//
// A workload is a city-like surface seen from a satellite: a gently undulating ground with rectangular
// buildings (flat roofs and vertical walls), covered by surfels (about 80% on ground and roofs, 20% on walls),
// viewed by a near-nadir affine camera at 0.5 m per pixel (10 deg off nadir, slight skew). The render is the
// main view of the image formation: 3 albedo channels, altitude and alpha; the backward takes gradients of all
// three.
//
// Figures: fwd_ms and fwd_bwd_ms are medians over the repeats; pairs_per_s is the (surfel, pixel) pairs the
// forward evaluated (the pixels of each surfel's per-row spans inside its tiles, on rows not yet finished)
// per second of forward; gflops counts kFlopsPerPairForward + kFlopsPerPairBackward per evaluated pair over the
// forward + backward time (each pair is evaluated again in the backward; pairs behind the early stop are not).
// speedup_vs_dense = dense reference forward time / tiled forward time; the dense reference is run on workloads
// with at most kDenseMaxPairs surfel x pixel products and extrapolated from its measured pair rate (it is linear
// in surfels x pixels) on the others, which the report marks.

#include <cstdint>
#include <string>
#include <vector>

#include "splat/camera.h"
#include "splat/surfels.h"

namespace satsplat::splat {

class RasterBackend;  // splat/backend.h

// Floating-point operations per evaluated pair, counted from EvalPair + blending (pair_math.h, rasterizer.cc):
// forward: offset 2, (u, v) 6, rho_3d 3, rho_2d 4, exp 1, alpha 1, transmittance 2, weight 1, 3 albedo 6,
// altitude value 4 and blend 2 (= 32, rounded up to 36 for the compares and clamps); backward: the forward
// evaluation again (20), the recovered transmittance 2, the weighted gradient dot product 10, dL/dalpha 4,
// dL/dvalue 4, BackwardPair 26, feature gradients 6 (= 72).
inline constexpr double kFlopsPerPairForward = 36.0;
inline constexpr double kFlopsPerPairBackward = 72.0;
// The dense reference is timed only when surfels x pixels is at most this, so that timing it stays affordable
// (docs/benchmarks.md, "Rasterizer", lists its times); larger workloads use its measured pair rate.
inline constexpr double kDenseMaxPairs = 1.5e9;
// Ground sampling distance of the workloads (metres per pixel), as in WorldView-3 crops (docs/benchmarks.md,
// "Rasterizer", describes the workloads).
inline constexpr double kBenchGsdM = 0.5;

struct CityScene {
  Surfels<float> surfels;
  AffineCamera camera;
};

// The seeded city workload (see the header comment). Same inputs -> the same scene on every machine.
CityScene MakeCityScene(int surfel_count, int width, int height, std::uint64_t seed);

struct RasterWorkloadSpec {
  int surfels = 0;
  int width = 0;
  int height = 0;
};

struct RasterBenchOptions {
  std::vector<RasterWorkloadSpec> workloads = {{2000, 128, 128}, {20000, 256, 256}, {100000, 512, 512}};
  int repeats = 7;
  std::uint64_t seed = 20240914;
  bool run_dense = true;
  const RasterBackend* backend = nullptr;  // the rasterizer timed (splat/backend.h); null: the CPU's
};

struct RasterWorkloadResult {
  int surfels = 0;
  int width = 0;
  int height = 0;
  double fwd_ms = 0;
  double fwd_bwd_ms = 0;
  double pairs_per_s = 0;
  double gflops = 0;
  double speedup_vs_dense = 0;
  double dense_ms = 0;
  bool dense_extrapolated = false;
  std::int64_t pairs = 0;
  std::int64_t tile_entries = 0;
  // Split of fwd_bwd_ms (medians): projection + binning + sort, forward raster, backward raster + reduction +
  // per-surfel backward.
  double setup_ms = 0;
  double raster_fwd_ms = 0;
  double bwd_ms = 0;
};

struct RasterBenchReport {
  std::vector<RasterWorkloadResult> workloads;
  int threads = 0;
  std::string backend = "cpu";  // RasterBackend::name() of the timed rasterizer
  double flops_per_pair = kFlopsPerPairForward + kFlopsPerPairBackward;
};

RasterBenchReport RunRasterBenchmark(const RasterBenchOptions& options);

}  // namespace satsplat::splat
