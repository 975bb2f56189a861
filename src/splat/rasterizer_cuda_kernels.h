#pragma once
// Internal interface between rasterizer_cuda.cc (g++: Eigen, inputs checks, DensifyStats, dL/db) and
// rasterizer_cuda.cu (nvcc: device buffers, kernels and their launches). Raw pointers (raster_arrays.h) and
// pair_math.h's plain structs only: no Eigen, no CUDA type, so both compilers read it.

#include <cstddef>
#include <memory>

#include "splat/pair_math.h"
#include "splat/raster_arrays.h"

namespace satsplat::splat::cuda_detail {

// True when cudaGetDeviceCount finds a device (the error of a missing driver or device is cleared).
bool DeviceAvailable();
// Devices cudaGetDeviceCount finds (0 without a driver); the device the calling host thread uses
// (cudaSetDevice); the free memory of the current device (cudaMemGetInfo) plus the blocks this process keeps
// cached for reuse there. std::runtime_error on a CUDA error.
int DeviceCount();
void SelectDevice(int device);
std::size_t FreeDeviceBytes();
// Frees the blocks the rasterizer keeps cached on the current device (what an allocation elsewhere that ran out
// of memory tries before failing: cuda_array.cuh's DeviceMalloc).
void ReleaseCachedBlocks();

// Device buffers of one render (rasterizer_cuda.cu): the surfels, their projection, the tile lists and the
// per-pixel state the backward starts from.
struct DeviceState;
void DestroyDeviceState(DeviceState* state);
struct DeviceStateDeleter {
  void operator()(DeviceState* state) const { DestroyDeviceState(state); }
};
using DeviceStatePtr = std::unique_ptr<DeviceState, DeviceStateDeleter>;

// Renders the surfels (host or device arrays) into the requested planes (host or device memory: every copy
// infers its direction, cudaMemcpyDefault); *state is created when null, else its buffers are reused. Throws
// std::runtime_error when a CUDA call fails.
void Forward(const SurfelArrays& surfels, const PairCamera<float>& camera, int width, int height,
             const OutputRequest& request, const ImagePointers<float>& out, DeviceStatePtr* state);

// Backward of the forward that filled `state`, for the output gradients `og` (null planes count as zero); `og`
// and `out` in host or device memory.
void Backward(const DeviceState& state, const ImagePointers<const float>& og, bool deterministic,
              const GradArrays& out);

// What the state's forward was: surfel count, channels, image size and whether features and the distortion's
// W1, W2 were rendered (RenderBackwardCuda's checks).
struct StateInfo {
  bool valid = false;  // the forward finished (a failed one leaves the state unusable)
  int count = 0, channels = 0, width = 0, height = 0;
  bool features = false, distortion = false;
};
StateInfo Info(const DeviceState& state);
// Device bytes the state's buffers hold (what a forward keeps; splat::PlanRenderMemory's forward_bytes).
std::size_t StateBytes(const DeviceState& state);

}  // namespace satsplat::splat::cuda_detail
