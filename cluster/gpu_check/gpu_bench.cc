// The CUDA backend's probe and benchmark on a GPU machine (cluster/gpu_check.sh): the parity probe of
// compute.backend = cuda, then `bench raster`'s workloads on the device and on the CPU in the same run, with the
// device's speed-up over the CPU per workload. Prints the lines docs/benchmarks.md records.
#include <omp.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "compute/parity_probe.h"
#include "splat/bench.h"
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
  return probe.passed ? 0 : 2;
}
