// The Adam step on the device (adam_cuda.h).
#include <cuda_runtime.h>

#include <cstddef>
#include <stdexcept>
#include <string>

#include "optim/adam_cuda.h"
#include "optim/adam_math.h"

namespace satsplat::optim {

namespace {

constexpr int kAdamBlock = 256;

void Check(cudaError_t err, const char* what) {
  if (err != cudaSuccess) {
    throw std::runtime_error(std::string("optim CUDA Adam: ") + what + ": " + cudaGetErrorName(err) + ": " +
                             cudaGetErrorString(err));
  }
}

// A device copy of `count` T, freed with the object.
template <typename T>
class DeviceArray {
 public:
  DeviceArray(const T* host, std::size_t count) : count_(count) {
    if (count == 0 || host == nullptr) return;
    Check(cudaMalloc(&ptr_, count * sizeof(T)), "cudaMalloc");
    Check(cudaMemcpy(ptr_, host, count * sizeof(T), cudaMemcpyHostToDevice), "cudaMemcpy to device");
  }
  ~DeviceArray() {
    if (ptr_ != nullptr) cudaFree(ptr_);
  }
  DeviceArray(const DeviceArray&) = delete;
  DeviceArray& operator=(const DeviceArray&) = delete;
  T* get() const { return ptr_; }
  void Download(T* host) const {
    if (ptr_ != nullptr) {
      Check(cudaMemcpy(host, ptr_, count_ * sizeof(T), cudaMemcpyDeviceToHost), "cudaMemcpy to host");
    }
  }

 private:
  T* ptr_ = nullptr;
  std::size_t count_ = 0;
};

__global__ void AdamKernelDevice(float* param, const float* grad, double* m, double* v, long long n, int width,
                                 const char* active, AdamStepConstants k) {
  const long long i = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i >= n) return;
  if (active != nullptr && active[i / width] == 0) return;
  AdamElement(param + i, static_cast<double>(grad[i]), m + i, v + i, k);
}

}  // namespace

void AdamKernelCuda(int device, float* param, const float* grad, double* m, double* v, std::size_t n, int width,
                    const char* active, const AdamStepConstants& k) {
  if (n == 0) return;
  if (width <= 0 || n % static_cast<std::size_t>(width) != 0) {
    throw std::invalid_argument("optim::AdamKernelCuda: " + std::to_string(n) + " values are not rows of " +
                                std::to_string(width));
  }
  Check(cudaSetDevice(device), "cudaSetDevice");
  DeviceArray<float> p(param, n);
  DeviceArray<float> g(grad, n);
  DeviceArray<double> dm(m, n), dv(v, n);
  DeviceArray<char> act(active, active != nullptr ? n / static_cast<std::size_t>(width) : 0);
  const long long count = static_cast<long long>(n);
  AdamKernelDevice<<<static_cast<unsigned>((count + kAdamBlock - 1) / kAdamBlock), kAdamBlock>>>(
      p.get(), g.get(), dm.get(), dv.get(), count, width, act.get(), k);
  Check(cudaGetLastError(), "AdamKernelDevice");
  p.Download(param);
  dm.Download(m);
  dv.Download(v);
}

}  // namespace satsplat::optim
