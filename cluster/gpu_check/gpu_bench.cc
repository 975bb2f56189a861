// The CUDA backend's probe and benchmark on a GPU machine (cluster/gpu_check.sh): the parity probe of
// compute.backend = cuda, then `bench raster`'s workloads on the device and on the CPU in the same run, with the
// device's speed-up over the CPU per workload, then the optimise stage's step (optim::Trainer, the paper's options
// without densification) on a city workload on both. Prints the lines docs/benchmarks.md records.
#include <omp.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "compute/parity_probe.h"
#include "geo/sun.h"
#include "optim/resident_step_cuda.h"
#include "optim/trainer.h"
#include "splat/bench.h"
#include "splat/image_formation.h"
#include "splat/rasterizer_cuda.h"

namespace {

using satsplat::splat::RasterBenchOptions;
using satsplat::splat::RasterBenchReport;

void Print(const char* what, const RasterBenchReport& r) {
  std::printf("%s (%s, %d OpenMP threads):\n", what, r.backend.c_str(), r.threads);
  std::printf("%8s %9s %9s %11s %9s\n", "surfels", "size", "fwd_ms", "fwd_bwd_ms", "bwd_ms");
  for (const auto& w : r.workloads) {
    const std::string size = std::to_string(w.width) + "x" + std::to_string(w.height);
    std::printf("%8d %9s %9.3f %11.3f %9.3f\n", w.surfels, size.c_str(), w.fwd_ms, w.fwd_bwd_ms, w.bwd_ms);
  }
}

// Milliseconds a step of a trainer over four views of a `surfels` city workload at `size` px (targets rendered
// from the scene with shadows; the model starts from the scene lifted by 0.5 m), after two warm-up steps.
// resident: the step resident on device 0 (optim/resident_step_cuda.h), else the trainer's own with `backend`'s
// renders.
double TrainerStepMs(const satsplat::splat::RasterBackend* backend, int surfels, int size, int steps,
                     bool resident = false) {
  using namespace satsplat;
  const splat::CityScene city = splat::MakeCityScene(surfels, size, size, 20240914);
  std::vector<optim::TrainingView> views;
  for (int k = 0; k < 4; ++k) {
    optim::TrainingView v;
    v.name = "v" + std::to_string(k);
    v.camera = city.camera;
    v.camera.W(0, 2) += 0.2 * (k % 2 == 0 ? 1 : -1);  // a few degrees off nadir, four ways
    v.camera.W(1, 2) += 0.2 * (k < 2 ? 1 : -1);
    v.sun_dir_in_tile = geo::SunDirection(120.0 + 30 * k, 50.0);
    const splat::SunCamera sun = geo::MakeSunCamera(v.camera, v.sun_dir_in_tile);
    v.target = splat::RenderSatelliteView<float>(city.surfels, v.camera, sun.camera, {}, {}).rendered;
    views.push_back(std::move(v));
  }
  optim::SceneModel init;
  init.surfels = city.surfels;
  for (int i = 0; i < init.surfels.size(); ++i) init.surfels.means_in_tile(i, 2) += 0.5f;
  optim::OptimiseOptions o;
  o.densification.start = o.densification.stop = 1 << 30;  // a fixed surfel count
  o.backend = backend;
  optim::Trainer t(std::move(views), std::move(init), o, 0.5 * size * splat::kBenchGsdM, splat::kBenchGsdM);
  if (resident) t.SetResidentStep(optim::MakeCudaResidentStep(0, o, t.depth_unit_m()));
  t.Step();
  t.Step();
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < steps; ++k) t.Step();
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count() / steps;
}

}  // namespace

int main(int argc, char** argv) {
  const int repeats = argc > 1 ? std::atoi(argv[1]) : 9;
  if (!satsplat::splat::CudaDeviceAvailable()) {
    std::fprintf(stderr, "gpu_bench: no CUDA device\n");
    return 1;
  }
  const satsplat::splat::RasterBackend& cuda = satsplat::splat::CudaBackend(0);
  const satsplat::compute::ProbeResult probe = satsplat::compute::ProbeParity(cuda);
  std::printf("parity probe on %s: %s (outputs %.2e, gradients %.2e relative)%s%s\n", cuda.name().c_str(),
              probe.passed ? "passed" : "FAILED", probe.output_error, probe.grad_error, probe.passed ? "" : ": ",
              probe.failure.c_str());
  RasterBenchOptions o;
  o.repeats = repeats;
  o.run_dense = false;
  o.backend = &cuda;
  const RasterBenchReport device = satsplat::splat::RunRasterBenchmark(o);
  o.backend = nullptr;
  const RasterBenchReport cpu = satsplat::splat::RunRasterBenchmark(o);
  Print("device", device);
  Print("cpu", cpu);
  for (std::size_t k = 0; k < device.workloads.size(); ++k) {
    const auto &d = device.workloads[k], &c = cpu.workloads[k];
    std::printf("speed-up %d surfels at %dx%d: forward %.1fx, forward + backward %.1fx\n", d.surfels, d.width,
                d.height, c.fwd_ms / d.fwd_ms, c.fwd_bwd_ms / d.fwd_bwd_ms);
  }
  // The training step: 100k surfels at 512^2 (the rasterizer's largest workload), 10 steps a backend.
  const double step_resident = TrainerStepMs(&cuda, 100000, 512, 10, true);
  const double step_cuda = TrainerStepMs(&cuda, 100000, 512, 10);
  const double step_cpu = TrainerStepMs(nullptr, 100000, 512, 10);
  std::printf(
      "trainer step, 100000 surfels, 4 views of 512x512: resident %.1f ms, device renders %.1f ms, cpu %.1f ms "
      "(%d OpenMP threads); speed-up resident %.1fx, device renders %.1fx\n",
      step_resident, step_cuda, step_cpu, omp_get_max_threads(), step_cpu / step_resident, step_cpu / step_cuda);
  // A DFC2019-size tile: 2 M surfels, views of 1024^2, the step resident; the paper's 12,000 iterations projected.
  const double step_tile = TrainerStepMs(&cuda, 2000000, 1024, 5, true);
  std::printf("resident step, 2000000 surfels, 4 views of 1024x1024: %.1f ms; 12000 iterations %.1f min\n",
              step_tile, step_tile * 12000 / 60000.0);
  return probe.passed ? 0 : 2;
}
