#pragma once
// The rasterizer behind one interface (docs/architecture.md, "Compute backends"): the CPU rasterizer
// (rasterizer.h) or a device's (rasterizer_cuda.h, CudaBackend), chosen once per run (src/compute) and handed to
// every render through RenderOptions::backend, so that the image formation, the trainer and the refine stage
// render on either without knowing which. A backend renders float surfels (the trainer's type); the double
// instantiations of Render stay the CPU reference.
//
// Also the device memory plan of one render: the bytes a device backend's buffers take for a forward and its
// backward, from the surfel count, the entries (surfel, tile) and the image size, so that a run can refuse a
// tile that cannot fit before it starts (compute.gpu_memory_gb).

#include <Eigen/Core>
#include <cstddef>
#include <string>

#include "splat/rasterizer.h"

namespace satsplat::splat {

class RasterBackend {
 public:
  virtual ~RasterBackend() = default;
  // "cpu", "cuda:0", ...: for logs and errors.
  virtual std::string name() const = 0;
  // True for a device backend: its memory is planned (MemoryAvailableBytes) and its state is RenderState::device.
  virtual bool on_device() const = 0;
  // Render (rasterizer.h) for float surfels; *state is not null. Errors as Render's (std::invalid_argument on
  // bad inputs, std::runtime_error on a device failure).
  virtual RenderOutputs<float> Render(const Surfels<float>& surfels, const AffineCamera& camera,
                                      const RenderOptions& options, RenderState<float>* state) const = 0;
  // RenderBackwardAdd (rasterizer.h) for a state this backend's Render filled.
  virtual void BackwardAdd(const Surfels<float>& surfels, const AffineCamera& camera, const RenderOptions& options,
                           const RenderState<float>& state, const OutputGrads<float>& output_grads,
                           Surfels<float>* grad_surfels, Eigen::Vector2d* grad_b, DensifyStats* stats) const = 0;
  // Free memory of the backend's device when asked, bytes; 0 for the CPU (whose memory is not planned).
  virtual std::size_t MemoryAvailableBytes() const { return 0; }
  // The device's index for a device backend (what a device-resident step runs on), -1 for the CPU.
  virtual int device() const { return -1; }
};

// The CPU rasterizer as a backend (RenderCpu, RenderBackwardAddCpu). A process-wide object.
const RasterBackend& CpuBackend();

// Entries (surfel, 16x16 tile) per surfel that a plan assumes when it has no render to count them from: a surfel
// whose pixel box spans at most 16 px overlaps at most 2 x 2 tiles. The city workloads of `satsplat bench
// raster` count 2.4-3.3 (docs/benchmarks.md, "Compute backends"). An assumption, not a bound: large surfels
// (early in training, coarse sun views) cover more tiles.
inline constexpr double kPlannedEntriesPerSurfel = 4.0;

// Device bytes of one render on a device backend (rasterizer_cuda.cu's buffers, the largest CUB scratch counted
// as large as the data it sorts): `forward` what the state keeps until its backward (surfels, projections, tile
// lists, per-pixel state, outputs), `backward` what the backward adds while it runs (output gradients, per-entry
// records in deterministic mode, per-surfel sums and gradients).
struct RenderMemoryPlan {
  std::size_t forward_bytes = 0;
  std::size_t backward_bytes = 0;
  std::size_t Peak() const { return forward_bytes + backward_bytes; }
};
RenderMemoryPlan PlanRenderMemory(int surfels, int channels, int width, int height, double entries_per_surfel,
                                  bool deterministic);

}  // namespace satsplat::splat
