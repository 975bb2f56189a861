// The CUDA side of the executor of image_formation_kernels.h (raster_executor_cuda_kernels.h): its buffers,
// copies, element launches, the finite range by CUB's reductions, and the sums after a backward.
#include <cuda_runtime.h>

#include <cmath>
#include <cub/device/device_reduce.cuh>
#include <cuda/std/limits>
#include <vector>

#include "splat/cuda_array.cuh"
#include "splat/cuda_executor.cuh"
#include "splat/image_formation_math.h"
#include "splat/launch_on_device.cuh"
#include "splat/raster_executor_cuda_kernels.h"

namespace satsplat::splat::cuda_detail {

namespace {

constexpr const char* kWho = "splat CUDA executor";
constexpr int kThreads = 256;

void Check(cudaError_t err, const char* what) { CheckCuda(err, kWho, what); }
unsigned Blocks(long long n) { return static_cast<unsigned>((n + kThreads - 1) / kThreads); }

// lo candidates (finite: v, else +inf) in [0, n), hi candidates (finite: v, else -inf) in [n, 2n).
__global__ void RangeCandidatesKernel(const float* v, long long n, double* out) {
  const long long i = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const double d = static_cast<double>(v[i]);
  const bool finite = isfinite(d);
  out[i] = finite ? d : ::cuda::std::numeric_limits<double>::infinity();
  out[n + i] = finite ? d : -::cuda::std::numeric_limits<double>::infinity();
}

__global__ void AddKernel(float* dst, const float* src, long long n) {
  const long long i = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < n) dst[i] += src[i];
}

// One block per `block` surfels: its dL/dx0 sums (a strided sum per thread, then a tree: the same rounding on
// every run) into partial[2 b], partial[2 b + 1], and the statistics of each visible surfel.
__global__ void BackwardSumsKernel(const float* grad_x0, const int* entry_count, long long n, int block,
                                   double* partial, double* norm_sum, int* visible_count) {
  __shared__ double sx[kThreads], sy[kThreads];
  const long long begin = static_cast<long long>(blockIdx.x) * block;
  const long long end = begin + block < n ? begin + block : n;
  double ax = 0, ay = 0;
  for (long long i = begin + threadIdx.x; i < end; i += kThreads) {
    if (entry_count[i] == 0) continue;  // invisible: a zero gradient
    const double x = static_cast<double>(grad_x0[2 * i]), y = static_cast<double>(grad_x0[2 * i + 1]);
    ax += x;
    ay += y;
    if (norm_sum != nullptr) {
      norm_sum[i] += sqrt(x * x + y * y);
      visible_count[i] += 1;
    }
  }
  sx[threadIdx.x] = ax;
  sy[threadIdx.x] = ay;
  __syncthreads();
  for (int stride = kThreads / 2; stride > 0; stride /= 2) {
    if (static_cast<int>(threadIdx.x) < stride) {
      sx[threadIdx.x] += sx[threadIdx.x + stride];
      sy[threadIdx.x] += sy[threadIdx.x + stride];
    }
    __syncthreads();
  }
  if (threadIdx.x == 0) {
    partial[2 * blockIdx.x] = sx[0];
    partial[2 * blockIdx.x + 1] = sy[0];
  }
}

}  // namespace

template <typename T>
CudaBuffer<T>::~CudaBuffer() {
  if (ptr_ != nullptr) cudaFree(ptr_);
}

template <typename T>
T* CudaBuffer<T>::Get(std::size_t count) {
  if (count > size_) {
    if (ptr_ != nullptr) cudaFree(ptr_);
    ptr_ = nullptr;
    size_ = 0;
    ptr_ = static_cast<T*>(DeviceMalloc(count * sizeof(T), kWho));
    size_ = count;
  }
  return ptr_;
}

template class CudaBuffer<float>;
template class CudaBuffer<double>;
template class CudaBuffer<int>;
template class CudaBuffer<unsigned char>;
template class CudaBuffer<char>;
template class CudaBuffer<signed char>;
template class CudaBuffer<long long>;

template void LaunchOnDevice(long long, const image_formation_detail::NormaliseByAlphaFn<float>&);
template void LaunchOnDevice(long long, const image_formation_detail::NormaliseByAlphaBackwardFn<float>&);
template void LaunchOnDevice(long long, const image_formation_detail::CopyFn&);
template void LaunchOnDevice(long long, const image_formation_detail::AddFn&);
template void LaunchOnDevice(long long, const image_formation_detail::FillFn&);

void CopyBytes(void* dst, const void* src, std::size_t bytes) {
  if (bytes > 0) Check(cudaMemcpy(dst, src, bytes, cudaMemcpyDefault), "cudaMemcpy");
}

bool FiniteRangeOnDevice(const float* v, long long n, CudaBuffer<double>* scratch, double* lo, double* hi) {
  if (n <= 0) return false;
  double* c = scratch->Get(2 * static_cast<std::size_t>(n) + 2);
  double* result = c + 2 * n;
  RangeCandidatesKernel<<<Blocks(n), kThreads>>>(v, n, c);
  Check(cudaGetLastError(), "RangeCandidatesKernel");
  std::size_t bytes_min = 0, bytes_max = 0;
  Check(cub::DeviceReduce::Min(nullptr, bytes_min, c, result, n), "cub::DeviceReduce::Min (size)");
  Check(cub::DeviceReduce::Max(nullptr, bytes_max, c + n, result + 1, n), "cub::DeviceReduce::Max (size)");
  const std::size_t bytes = bytes_min > bytes_max ? bytes_min : bytes_max;
  DeviceArray<unsigned char> temp(bytes > 0 ? bytes : 1, kWho);  // a null temporary only asks the size
  std::size_t b1 = bytes, b2 = bytes;
  Check(cub::DeviceReduce::Min(temp.get(), b1, c, result, n), "cub::DeviceReduce::Min");
  Check(cub::DeviceReduce::Max(temp.get(), b2, c + n, result + 1, n), "cub::DeviceReduce::Max");
  double range[2];
  Check(cudaMemcpy(range, result, sizeof(range), cudaMemcpyDeviceToHost), "cudaMemcpy of the range");
  if (!(range[0] <= range[1])) return false;
  *lo = range[0];
  *hi = range[1];
  return true;
}

double SumOnDevice(const double* v, long long n, long long width, CudaBuffer<double>* scratch) {
  if (n <= 0) return 0.0;
  const long long rows = (n + width - 1) / width;
  double* sums = scratch->Get(static_cast<std::size_t>(rows));
  RowSumsKernel<double><<<static_cast<unsigned>(rows), kExecutorThreads>>>(v, n, width, sums);
  Check(cudaGetLastError(), "RowSumsKernel");
  std::vector<double> host(static_cast<std::size_t>(rows));
  Check(cudaMemcpy(host.data(), sums, host.size() * sizeof(double), cudaMemcpyDeviceToHost),
        "cudaMemcpy of the row sums");
  double total = 0.0;
  for (const double x : host) total += x;
  return total;
}

void AddOnDevice(float* dst, const float* src, long long n) {
  if (n <= 0) return;
  AddKernel<<<Blocks(n), kThreads>>>(dst, src, n);
  Check(cudaGetLastError(), "AddKernel");
}

void BackwardSumsOnDevice(const float* grad_x0, const int* entry_count, long long n, int block,
                          CudaBuffer<double>* scratch, double* grad2d_norm_sum, int* visible_count, double b[2]) {
  b[0] = b[1] = 0.0;
  if (n <= 0) return;
  const long long blocks = (n + block - 1) / block;
  double* partial = scratch->Get(2 * static_cast<std::size_t>(blocks));
  BackwardSumsKernel<<<static_cast<unsigned>(blocks), kThreads>>>(grad_x0, entry_count, n, block, partial,
                                                                  grad2d_norm_sum, visible_count);
  Check(cudaGetLastError(), "BackwardSumsKernel");
  std::vector<double> host(2 * static_cast<std::size_t>(blocks));
  Check(cudaMemcpy(host.data(), partial, host.size() * sizeof(double), cudaMemcpyDeviceToHost),
        "cudaMemcpy of the dL/db partials");
  for (long long k = 0; k < blocks; ++k) {
    b[0] += host[2 * static_cast<std::size_t>(k)];
    b[1] += host[2 * static_cast<std::size_t>(k) + 1];
  }
}

}  // namespace satsplat::splat::cuda_detail
