#pragma once
// For CUDA translation units only (it calls the CUDA runtime): the error check and the one-call device array of
// the parity entry points (shading_cuda.cu, optim/adam_cuda.cu), which allocate for one call and free after it.
// The rasterizer's buffers, which live across renders, come from rasterizer_cuda.cu's block cache instead.
#include <cuda_runtime.h>

#include <cstddef>
#include <stdexcept>
#include <string>

namespace satsplat::splat::cuda_detail {

// std::runtime_error "<who>: <what>: <CUDA error name>: <description>" unless err is cudaSuccess.
inline void CheckCuda(cudaError_t err, const char* who, const char* what) {
  if (err != cudaSuccess) {
    throw std::runtime_error(std::string(who) + ": " + what + ": " + cudaGetErrorName(err) + ": " +
                             cudaGetErrorString(err));
  }
}

void ReleaseCachedBlocks();  // rasterizer_cuda_kernels.h

// `bytes` of device memory on the current device; when the device is out of memory, the rasterizer's cached
// blocks are freed and the allocation tried once more (the cache keeps blocks of earlier, larger renders).
inline void* DeviceMalloc(std::size_t bytes, const char* who) {
  void* ptr = nullptr;
  cudaError_t err = cudaMalloc(&ptr, bytes);
  if (err == cudaErrorMemoryAllocation) {
    cudaGetLastError();  // clear it
    ReleaseCachedBlocks();
    err = cudaMalloc(&ptr, bytes);
  }
  CheckCuda(err, who, "cudaMalloc");
  return ptr;
}

// `count` T on the current device (none for 0), freed with the object; `who` names the caller in errors.
template <typename T>
class DeviceArray {
 public:
  DeviceArray(std::size_t count, const char* who) : count_(count), who_(who) {
    if (count > 0) ptr_ = static_cast<T*>(DeviceMalloc(count * sizeof(T), who_));
  }
  // A device copy of `count` values in host or device memory (none when `host` is null).
  DeviceArray(const T* host, std::size_t count, const char* who) : DeviceArray(host != nullptr ? count : 0, who) {
    Upload(host);
  }
  ~DeviceArray() {
    if (ptr_ != nullptr) cudaFree(ptr_);
  }
  DeviceArray(const DeviceArray&) = delete;
  DeviceArray& operator=(const DeviceArray&) = delete;
  T* get() const { return ptr_; }
  // Upload's source and Download's destination may be host or device memory (cudaMemcpyDefault: the direction
  // inferred from the pointers), so that a device-resident caller's buffers go in and out without a host copy.
  void Upload(const T* host) {
    if (count_ > 0) {
      CheckCuda(cudaMemcpy(ptr_, host, count_ * sizeof(T), cudaMemcpyDefault), who_, "cudaMemcpy to device");
    }
  }
  void Download(T* host) const {
    if (count_ > 0) {
      CheckCuda(cudaMemcpy(host, ptr_, count_ * sizeof(T), cudaMemcpyDefault), who_, "cudaMemcpy from device");
    }
  }
  void Zero() {
    if (count_ > 0) CheckCuda(cudaMemset(ptr_, 0, count_ * sizeof(T)), who_, "cudaMemset");
  }

 private:
  T* ptr_ = nullptr;
  std::size_t count_ = 0;
  const char* who_;
};

}  // namespace satsplat::splat::cuda_detail
