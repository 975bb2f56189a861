#pragma once
// compute.backend (auto | cpu | cuda) resolved to the rasterizer a run renders with (splat/backend.h):
//   cpu   the CPU rasterizer;
//   cuda  the rank's CUDA device (its bound GPU, else device 0), which must exist and pass the parity probe
//         (compute/parity_probe.h): otherwise an Error at the start of the run, naming why;
//   auto  (the default) the CPU while the CUDA backend is built but not yet verified on a GPU
//         (kCudaBackendVerified); once verified, cuda where the build has it, a device is visible and it passes
//         the probe, else the CPU. The log line says which and why.
// What runs where on a device backend: every render of the backend interface; the jobs' optimise and refine
// stages also make the training step resident on the device (compute/resident.h).

#include <string>
#include <string_view>

#include "splat/backend.h"

namespace satsplat::compute {

enum class BackendChoice { kAuto, kCpu, kCuda };
inline constexpr const char* kBackendChoices = "auto, cpu or cuda";
// Whether the CUDA backend has passed its parity suite on a GPU (cluster/gpu_check.sh; docs/benchmarks.md,
// "Compute backends"). Until it has, auto keeps the CPU and cuda says, in its log line, that it is unverified.
inline constexpr bool kCudaBackendVerified = false;

// Error "expects auto, cpu or cuda, got '...'" for anything else.
BackendChoice ParseBackendChoice(std::string_view text);
std::string_view ToString(BackendChoice choice);

// True when this build has the CUDA backend (SATSPLAT_CUDA found nvcc).
bool CudaBackendBuilt();

struct SelectedBackend {
  const splat::RasterBackend* raster = nullptr;  // never null: CpuBackend() or a device's
  std::string description;                       // for the log: what was chosen and why
};

// The backend for `choice`. gpu_device: the rank's bound device (cluster::BindGpu, an index into
// CUDA_VISIBLE_DEVICES), -1 when none is bound (a single-process run: device 0 when one is visible).
// Error for cuda when the build has no CUDA backend, no device is visible, or the device fails the probe.
SelectedBackend SelectBackend(BackendChoice choice, int gpu_device);

}  // namespace satsplat::compute
