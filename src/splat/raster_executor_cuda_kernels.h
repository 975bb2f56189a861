#pragma once
// Internal interface between raster_executor_cuda.cc (g++: the executor of image_formation_kernels.h on a CUDA
// device, Eigen at its surface) and raster_executor_cuda.cu (nvcc: its buffers, copies and kernels). Plain
// pointers only: no Eigen, no CUDA type, both compilers read it. Everything works on the device current on the
// calling thread; std::runtime_error on a CUDA error.

#include <cstddef>

namespace satsplat::splat::cuda_detail {

// Device memory of `count` T, grown to the largest count asked (its contents are lost when it grows), freed with
// the object. Defined for float, double, int, long long and the char types.
template <typename T>
class CudaBuffer {
 public:
  CudaBuffer() = default;
  ~CudaBuffer();
  CudaBuffer(const CudaBuffer&) = delete;
  CudaBuffer& operator=(const CudaBuffer&) = delete;
  T* Get(std::size_t count);
  T* data() const { return ptr_; }

 private:
  T* ptr_ = nullptr;
  std::size_t size_ = 0;
};

// f(i) for i in [0, n), one thread each (launch_on_device.cuh). Instantiated for image_formation_math.h's functors
// here (raster_executor_cuda.cu) and for the resident step's in optim (resident_step_cuda.cu).
template <class F>
void LaunchOnDevice(long long n, const F& f);

// `bytes` from src to dst, either in host or device memory (the direction inferred from the pointers).
void CopyBytes(void* dst, const void* src, std::size_t bytes);

// The finite values' range of v (device, n values), with `scratch` for 2 n doubles; false when none is finite.
bool FiniteRangeOnDevice(const float* v, long long n, CudaBuffer<double>* scratch, double* lo, double* hi);

// The sum of n values (device) as per-row sums of `width` values (a fixed tree each) added in row order on the
// host: the same value on every run. `scratch` holds the row sums.
double SumOnDevice(const double* v, long long n, long long width, CudaBuffer<double>* scratch);

// dst[i] += src[i] for n values on the device.
void AddOnDevice(float* dst, const float* src, long long n);

// After a backward: dL/db = the sum of dL/dx0 (2 n, device) over the surfels in tiles (entry_count > 0), per block
// of `block` surfels then the blocks in order; the densification statistics (device, may be null) accumulated.
void BackwardSumsOnDevice(const float* grad_x0, const int* entry_count, long long n, int block,
                          CudaBuffer<double>* scratch, double* grad2d_norm_sum, int* visible_count, double b[2]);

}  // namespace satsplat::splat::cuda_detail
