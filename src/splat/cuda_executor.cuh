#pragma once
// For CUDA translation units only: the device executor of the kernels written over an executor (optim's
// loss_kernels.h and densify_kernels.h). Each Launch runs the functor one thread per element; Sum adds per-row
// block trees on the host in row order (the same value on every run); ExclusiveScan is CUB's; the scratch buffers
// (CudaBuffer) grow to the largest size asked and are kept across calls. Works on the device current when it runs.
// (The image formation's executor, which g++ code drives, is raster_executor_cuda.h.)
#include <cuda_runtime.h>

#include <cstddef>
#include <cub/device/device_scan.cuh>
#include <cuda/std/functional>
#include <vector>

#include "splat/cuda_array.cuh"
#include "splat/raster_executor_cuda_kernels.h"

namespace satsplat::splat::cuda_detail {

inline constexpr const char* kExecutorWho = "CUDA executor";
inline constexpr int kExecutorThreads = 256;  // per block of the element kernels and of the row sums

template <class F>
__global__ void ForEachKernel(long long n, F f) {
  const long long i = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < n) f(i);
}

// One block per row of `width` values (the last row of n may be short): a strided sum per thread, then a tree
// over the block: the same shape, so the same rounding, on every run.
// A template so that every translation unit that includes this header can instantiate it (a plain __global__
// function defined in a header would be defined twice).
template <typename T>
__global__ void RowSumsKernel(const T* values, long long n, long long width, T* row_sums) {
  __shared__ T part[kExecutorThreads];
  const long long begin = static_cast<long long>(blockIdx.x) * width;
  const long long end = begin + width < n ? begin + width : n;
  T acc = 0;
  for (long long i = begin + threadIdx.x; i < end; i += kExecutorThreads) acc += values[i];
  part[threadIdx.x] = acc;
  __syncthreads();
  for (int stride = kExecutorThreads / 2; stride > 0; stride /= 2) {
    if (static_cast<int>(threadIdx.x) < stride) part[threadIdx.x] += part[threadIdx.x + stride];
    __syncthreads();
  }
  if (threadIdx.x == 0) row_sums[blockIdx.x] = part[0];
}

class DeviceExecutor {
 public:
  template <class F>
  void Launch(long long n, const F& f) {
    if (n <= 0) return;
    ForEachKernel<<<static_cast<unsigned>((n + kExecutorThreads - 1) / kExecutorThreads), kExecutorThreads>>>(n,
                                                                                                              f);
    Check(cudaGetLastError(), "ForEachKernel");
  }
  double Sum(const double* values, long long n, long long width) {
    if (n <= 0) return 0.0;
    const long long rows = (n + width - 1) / width;
    double* sums = row_sums_.Get(static_cast<std::size_t>(rows));
    RowSumsKernel<double><<<static_cast<unsigned>(rows), kExecutorThreads>>>(values, n, width, sums);
    Check(cudaGetLastError(), "RowSumsKernel");
    host_row_sums_.resize(static_cast<std::size_t>(rows));
    Check(cudaMemcpy(host_row_sums_.data(), sums, static_cast<std::size_t>(rows) * sizeof(double),
                     cudaMemcpyDeviceToHost),
          "cudaMemcpy of the row sums");
    double total = 0.0;
    for (const double v : host_row_sums_) total += v;
    return total;
  }
  void ExclusiveScan(const int* in, long long* out, long long n) {
    if (n <= 0) return;
    // ExclusiveScan with a long long initial value, so that the running sum is 64-bit (ExclusiveSum's would be the
    // input's int).
    std::size_t bytes = 0;
    const ::cuda::std::plus<long long> plus;
    Check(cub::DeviceScan::ExclusiveScan(nullptr, bytes, in, out, plus, 0LL, n), "cub::DeviceScan (size)");
    Check(cub::DeviceScan::ExclusiveScan(scan_temp_.Get(bytes > 0 ? bytes : 1), bytes, in, out, plus, 0LL, n),
          "cub::DeviceScan::ExclusiveScan");
  }
  template <typename T>
  T Read(const T* p) {
    T v{};
    Check(cudaMemcpy(&v, p, sizeof(T), cudaMemcpyDeviceToHost), "cudaMemcpy of one value");
    return v;
  }
  double* Values(std::size_t n) { return values_.Get(n); }
  float* Planes(std::size_t n) { return planes_.Get(n); }
  float* Grads(std::size_t n) { return grads_.Get(n); }
  float* Filter(std::size_t n) { return filter_.Get(n); }
  void Upload(float* dst, const float* host, std::size_t n) {
    Check(cudaMemcpy(dst, host, n * sizeof(float), cudaMemcpyHostToDevice), "cudaMemcpy to device");
  }
  void Zero(float* p, std::size_t n) {
    if (n > 0) Check(cudaMemset(p, 0, n * sizeof(float)), "cudaMemset");
  }

 private:
  static void Check(cudaError_t err, const char* what) { CheckCuda(err, kExecutorWho, what); }

  CudaBuffer<double> values_, row_sums_;
  CudaBuffer<float> planes_, grads_, filter_;
  CudaBuffer<unsigned char> scan_temp_;
  std::vector<double> host_row_sums_;
};

}  // namespace satsplat::splat::cuda_detail
