#pragma once
// The differentiable 2DGS surfel rasterizer on a CUDA device (float only): the same function as Render and
// RenderBackward (rasterizer.h), with the same outputs, gradients, deterministic mode and DensifyStats.
//
// Forward on the device: one thread per surfel for the projection (pair_math.h's ProjectSurfel) and its tile
// count, an exclusive scan of the counts, one (tile << 32 | ordered bits of the centre depth) key per (surfel,
// tile) emitted in surfel-index order and a stable radix sort of the keys (so each tile's list is in centre depth
// order, ties by index: the CPU's order), the tile ranges, then one block of 16x16 threads per tile blending
// front to back over shared-memory batches of surfels, with the CPU's early stop and alpha skip.
// Backward: the same blocks back to front from the final transmittance and the contributor count, per-surfel
// sums by warp reduction; deterministic mode writes one record per (tile, entry) and reduces each surfel's
// records in entry order, otherwise warp sums are added atomically; then one thread per surfel runs the
// backward of the projection (pair_math.h's BackwardProjectedSurfel).
//
// This header holds no CUDA type: it compiles without nvcc. The device code is rasterizer_cuda.cu.

#include <cstddef>
#include <memory>

#include "splat/backend.h"
#include "splat/camera.h"
#include "splat/rasterizer.h"
#include "splat/surfels.h"

namespace satsplat::splat {

// Most surfels one RenderCuda takes: its kernels index the arrays with int (4 i for the quaternions).
inline constexpr int kMaxCudaSurfels = 0x7fffffff / 16;

// True when a CUDA device can be used; false (never an exception) without a driver or a device.
bool CudaDeviceAvailable();
// The CUDA devices this process sees (CUDA_VISIBLE_DEVICES applied); 0 without a driver.
int CudaDeviceCount();

// Device `device` (0 .. CudaDeviceCount() - 1) as a RasterBackend (splat/backend.h), named "cuda:<device>": its
// Render and BackwardAdd select the device on the calling thread (cudaSetDevice) and run RenderCuda and
// RenderBackwardCuda, with the CUDA state in RenderState::device; MemoryAvailableBytes is the device's free
// memory. A state this backend filled, held by no one else, keeps its device buffers for the next render
// (they only grow: a state reused across views of different sizes holds the largest). A process-wide object per
// device; std::runtime_error when the device does not exist.
const RasterBackend& CudaBackend(int device);

// What RenderCuda keeps on the device for RenderBackwardCuda (opaque; movable, not copyable).
class CudaRenderState {
 public:
  CudaRenderState();
  ~CudaRenderState();
  CudaRenderState(CudaRenderState&&) noexcept;
  CudaRenderState& operator=(CudaRenderState&&) noexcept;
  CudaRenderState(const CudaRenderState&) = delete;
  CudaRenderState& operator=(const CudaRenderState&) = delete;

  // Device memory the state holds, bytes (0 before a forward).
  std::size_t DeviceBytes() const;

  struct Impl;  // rasterizer_cuda.cc
  Impl* impl() { return impl_.get(); }
  const Impl* impl() const { return impl_.get(); }

 private:
  std::unique_ptr<Impl> impl_;
};

// Render (rasterizer.h) on the device. `state` may be null when no backward follows. Throws
// std::invalid_argument on bad inputs (as Render) and std::runtime_error without a device or when a CUDA call
// fails (with CUDA's error string).
RenderOutputs<float> RenderCuda(const Surfels<float>& surfels, const AffineCamera& camera,
                                const RenderOptions& options, CudaRenderState* state = nullptr);

// RenderBackward (rasterizer.h) on the device, for the state of a RenderCuda of the same surfels and camera:
// gradients are written (not accumulated) into `grads`; `stats` (optional, sized to the surfel count) is
// accumulated. Errors as RenderCuda's.
void RenderBackwardCuda(const Surfels<float>& surfels, const AffineCamera& camera, const RenderOptions& options,
                        const CudaRenderState& state, const OutputGrads<float>& output_grads,
                        RenderGrads<float>* grads, DensifyStats* stats = nullptr);

}  // namespace satsplat::splat
