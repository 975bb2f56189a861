// `satsplat bench raster [--json]`: the rasterizer benchmark of src/splat (splat/bench.h) on its fixed, seeded
// city workloads; a readable table, or JSON on stdout with the machine it ran on.
#include "splat/bench.h"

#include <omp.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <thread>

#include "cluster/commands/commands.h"
#include "compute/backend_choice.h"
#include "util/error.h"

namespace satsplat::cli {

namespace {

class BenchError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

std::string CpuModel() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) == 0) {
      const auto colon = line.find(':');
      if (colon != std::string::npos) {
        std::string model = line.substr(colon + 1);
        model.erase(0, model.find_first_not_of(" \t"));
        return model;
      }
    }
  }
  return "unknown";
}

std::string Compiler() {
#if defined(__clang__)
  return std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
  return "g++ " + std::to_string(__GNUC__) + "." + std::to_string(__GNUC_MINOR__) + "." +
         std::to_string(__GNUC_PATCHLEVEL__);
#else
  return "unknown";
#endif
}

std::string BuildType() {
#if defined(NDEBUG)
  return "Release";
#else
  return "Debug";
#endif
}

nlohmann::json MachineJson() {
  return {{"nproc", std::thread::hardware_concurrency()},
          {"omp_threads", omp_get_max_threads()},
          {"cpu", CpuModel()},
          {"compiler", Compiler()},
          {"build_type", BuildType()}};
}

void RunRaster(bool json, int repeats, bool dense, const std::string& backend) {
  splat::RasterBenchOptions options;
  if (repeats < 1) throw BenchError("bench raster: --repeats must be >= 1, got " + std::to_string(repeats));
  options.repeats = repeats;
  options.run_dense = dense;
  compute::BackendChoice choice = compute::BackendChoice::kCpu;
  try {
    choice = compute::ParseBackendChoice(backend);
  } catch (const Error& e) {
    throw BenchError(std::string("bench raster: --backend ") + e.what());
  }
  const compute::SelectedBackend selected = compute::SelectBackend(choice, -1);
  options.backend = selected.raster;
  if (!json) std::printf("backend: %s\n", selected.description.c_str());
  const splat::RasterBenchReport report = splat::RunRasterBenchmark(options);
  if (json) {
    nlohmann::json out;
    out["workloads"] = nlohmann::json::array();
    for (const splat::RasterWorkloadResult& r : report.workloads) {
      nlohmann::json w = {{"surfels", r.surfels},
                          {"width", r.width},
                          {"height", r.height},
                          {"fwd_ms", r.fwd_ms},
                          {"fwd_bwd_ms", r.fwd_bwd_ms},
                          {"pairs_per_s", r.pairs_per_s},
                          {"gflops", r.gflops},
                          {"speedup_vs_dense", dense ? nlohmann::json(r.speedup_vs_dense) : nlohmann::json()},
                          {"dense_ms", dense ? nlohmann::json(r.dense_ms) : nlohmann::json()},
                          {"dense_extrapolated", r.dense_extrapolated},
                          {"pairs", r.pairs},
                          {"tile_entries", r.tile_entries},
                          {"setup_ms", r.setup_ms},
                          {"raster_fwd_ms", r.raster_fwd_ms},
                          {"bwd_ms", r.bwd_ms}};
      out["workloads"].push_back(w);
    }
    out["flops_per_pair"] = report.flops_per_pair;
    out["backend"] = report.backend;
    out["machine"] = MachineJson();
    std::cout << out.dump(2) << "\n";
    return;
  }
  std::printf("rasterizer benchmark: %d threads, %s, %s %s\n", report.threads, CpuModel().c_str(),
              Compiler().c_str(), BuildType().c_str());
  std::printf("%8s %9s %9s %11s %9s %8s %10s %9s %9s %9s\n", "surfels", "size", "fwd_ms", "fwd_bwd_ms", "Mpairs/s",
              "GFLOP/s", "vs_dense", "setup_ms", "fwd_rast", "bwd_ms");
  for (const splat::RasterWorkloadResult& r : report.workloads) {
    const std::string size = std::to_string(r.width) + "x" + std::to_string(r.height);
    std::printf("%8d %9s %9.2f %11.2f %9.1f %8.2f %9.0f%s %9.2f %9.2f %9.2f\n", r.surfels, size.c_str(), r.fwd_ms,
                r.fwd_bwd_ms, r.pairs_per_s * 1e-6, r.gflops, r.speedup_vs_dense, r.dense_extrapolated ? "*" : " ",
                r.setup_ms, r.raster_fwd_ms, r.bwd_ms);
  }
  if (dense) std::printf("* dense reference time extrapolated from its measured pair rate\n");
}

}  // namespace

void RegisterBenchCommand(CLI::App& app) {
  CLI::App* bench = app.add_subcommand("bench", "Benchmarks on fixed, seeded workloads");
  bench->require_subcommand(1);
  CLI::App* raster = bench->add_subcommand("raster", "The 2DGS surfel rasterizer");
  auto json = std::make_shared<bool>(false);
  auto repeats = std::make_shared<int>(splat::RasterBenchOptions{}.repeats);
  auto no_dense = std::make_shared<bool>(false);
  raster->add_flag("--json", *json, "Print JSON on stdout instead of a table");
  raster->add_option("--repeats", *repeats, "Timed repetitions per workload (medians are reported)");
  raster->add_flag("--no-dense", *no_dense, "Skip the dense reference (speedup_vs_dense becomes null)");
  auto backend = std::make_shared<std::string>("cpu");
  raster->add_option("--backend", *backend, "Rasterizer to time: cpu (default), cuda, or auto (compute.backend)");
  raster->callback([json, repeats, no_dense, backend]() { RunRaster(*json, *repeats, !*no_dense, *backend); });
}

}  // namespace satsplat::cli
