// Google Benchmark of the tiled rasterizer on the seeded city workloads of splat/bench.h (not a ctest test).
//   build-splat/tests/splat/splat_raster_benchmark --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include "splat/bench.h"
#include "splat/rasterizer.h"

namespace satsplat::splat {
namespace {

constexpr std::uint64_t kSeed = RasterBenchOptions{}.seed;

RenderOptions MainViewOptions() {
  RenderOptions ro;
  ro.features = ro.depth = ro.alpha = true;
  ro.depth_measure = DepthMeasure::kAltitude;
  return ro;
}

OutputGrads<float> SmoothGrads(int w, int h) {
  OutputGrads<float> og;
  og.features = Image<float>(3, h, w, 1e-3f);
  og.depth = Image<float>(1, h, w, 1e-4f);
  og.alpha = Image<float>(1, h, w, 1e-3f);
  return og;
}

void BM_Forward(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0)), size = static_cast<int>(state.range(1));
  const CityScene scene = MakeCityScene(n, size, size, kSeed);
  const RenderOptions ro = MainViewOptions();
  RenderState<float> st;
  for (auto _ : state) {
    RenderOutputs<float> out = Render(scene.surfels, scene.camera, ro, &st);
    benchmark::DoNotOptimize(out.features.data.data());
  }
  state.counters["pairs/s"] =
      benchmark::Counter(static_cast<double>(st.pairs_evaluated), benchmark::Counter::kIsIterationInvariantRate);
}

void BM_ForwardBackward(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0)), size = static_cast<int>(state.range(1));
  const CityScene scene = MakeCityScene(n, size, size, kSeed);
  const RenderOptions ro = MainViewOptions();
  const OutputGrads<float> og = SmoothGrads(size, size);
  RenderState<float> st;
  RenderGrads<float> g;
  for (auto _ : state) {
    Render(scene.surfels, scene.camera, ro, &st);
    RenderBackward(scene.surfels, scene.camera, ro, st, og, &g);
    benchmark::DoNotOptimize(g.surfels.means_in_tile.data());
  }
  state.counters["GFLOP/s"] = benchmark::Counter(
      static_cast<double>(st.pairs_evaluated) * (kFlopsPerPairForward + kFlopsPerPairBackward) * 1e-9,
      benchmark::Counter::kIsIterationInvariantRate);
}

void BM_DenseReference(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0)), size = static_cast<int>(state.range(1));
  const CityScene scene = MakeCityScene(n, size, size, kSeed);
  const Surfels<double> sd = scene.surfels.Cast<double>();
  const RenderOptions ro = MainViewOptions();
  for (auto _ : state) {
    RenderOutputs<double> out = RenderDense(sd, scene.camera, ro);
    benchmark::DoNotOptimize(out.features.data.data());
  }
}

BENCHMARK(BM_Forward)->Args({2000, 128})->Args({20000, 256})->Args({100000, 512})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_ForwardBackward)
    ->Args({2000, 128})
    ->Args({20000, 256})
    ->Args({100000, 512})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DenseReference)->Args({2000, 128})->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace satsplat::splat

BENCHMARK_MAIN();
