#include "compute/backend_choice.h"

#include <fmt/format.h>

#include <cstdlib>

#include "compute/parity_probe.h"
#include "util/error.h"

#ifdef SATSPLAT_WITH_CUDA_BACKEND
#include "splat/rasterizer_cuda.h"
#endif

namespace satsplat::compute {

BackendChoice ParseBackendChoice(std::string_view text) {
  if (text == "auto") return BackendChoice::kAuto;
  if (text == "cpu") return BackendChoice::kCpu;
  if (text == "cuda") return BackendChoice::kCuda;
  Fail("expects {}, got '{}'", kBackendChoices, text);
}

std::string_view ToString(BackendChoice choice) {
  switch (choice) {
    case BackendChoice::kAuto:
      return "auto";
    case BackendChoice::kCpu:
      return "cpu";
    case BackendChoice::kCuda:
      return "cuda";
  }
  return "?";
}

bool CudaBackendBuilt() {
#ifdef SATSPLAT_WITH_CUDA_BACKEND
  return true;
#else
  return false;
#endif
}

namespace {

// The CUDA backend of `gpu_device` (device 0 when none is bound), or null with the reason in *why.
const splat::RasterBackend* CudaOrWhy(int gpu_device, std::string* why) {
#ifdef SATSPLAT_WITH_CUDA_BACKEND
  const int count = splat::CudaDeviceCount();
  const char* visible = std::getenv("CUDA_VISIBLE_DEVICES");
  if (count == 0) {
    *why = fmt::format("no CUDA device is visible (CUDA_VISIBLE_DEVICES={})", visible ? visible : "(unset)");
    return nullptr;
  }
  const int device = gpu_device >= 0 ? gpu_device : 0;
  if (device >= count) {
    *why = fmt::format("the rank's GPU {} is not among the {} visible devices", device, count);
    return nullptr;
  }
  const splat::RasterBackend& b = splat::CudaBackend(device);
  const ProbeResult probe = ProbeParity(b);
  if (!probe.passed) {
    *why = fmt::format("{} failed the parity probe against the CPU: {}", b.name(), probe.failure);
    return nullptr;
  }
  return &b;
#else
  (void)gpu_device;
  *why = "this build has no CUDA backend (built with SATSPLAT_CUDA=OFF or without nvcc)";
  return nullptr;
#endif
}

}  // namespace

SelectedBackend SelectBackend(BackendChoice choice, int gpu_device) {
  SelectedBackend s;
  s.raster = &splat::CpuBackend();
  if (choice == BackendChoice::kCpu) {
    s.description = "cpu (compute.backend = cpu)";
    return s;
  }
  if (choice == BackendChoice::kAuto && !kCudaBackendVerified) {
    s.description = CudaBackendBuilt()
                        ? "cpu (compute.backend = auto: the CUDA backend is built but not yet verified on a GPU; "
                          "compute.backend = cuda uses it)"
                        : "cpu (compute.backend = auto: this build has no CUDA backend)";
    return s;
  }
  std::string why;
  if (const splat::RasterBackend* cuda = CudaOrWhy(gpu_device, &why)) {
    s.raster = cuda;
    s.description = fmt::format("{} (compute.backend = {}; parity probe passed{})", cuda->name(), ToString(choice),
                                kCudaBackendVerified ? "" : "; the CUDA backend is not yet verified on a GPU");
    return s;
  }
  if (choice == BackendChoice::kCuda) Fail("compute.backend = cuda: {}", why);
  s.description = fmt::format("cpu (compute.backend = auto: {})", why);
  return s;
}

}  // namespace satsplat::compute
