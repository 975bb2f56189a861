#pragma once
// For CUDA translation units only: the definition of LaunchOnDevice (raster_executor_cuda_kernels.h), f(i) one
// thread each, so that each module instantiates it for its own functors (raster_executor_cuda.cu for
// image_formation_math.h's, optim's resident_step_cuda.cu for step_math.h's and densify_kernels.h's).
#include <cuda_runtime.h>

#include "splat/cuda_array.cuh"
#include "splat/raster_executor_cuda_kernels.h"

namespace satsplat::splat::cuda_detail {

inline constexpr int kLaunchThreads = 256;

template <class F>
__global__ void EachKernel(long long n, F f) {
  const long long i = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < n) f(i);
}

template <class F>
void LaunchOnDevice(long long n, const F& f) {
  if (n <= 0) return;
  EachKernel<<<static_cast<unsigned>((n + kLaunchThreads - 1) / kLaunchThreads), kLaunchThreads>>>(n, f);
  CheckCuda(cudaGetLastError(), "CUDA executor", "EachKernel");
}

}  // namespace satsplat::splat::cuda_detail
