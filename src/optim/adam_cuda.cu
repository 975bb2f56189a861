// The Adam step on the device (adam_cuda.h).
#include <cuda_runtime.h>

#include <cstddef>
#include <stdexcept>
#include <string>

#include "optim/adam_cuda.h"
#include "optim/adam_math.h"
#include "splat/cuda_array.cuh"

namespace satsplat::optim {

namespace {

constexpr int kAdamBlock = 256;

constexpr const char* kWho = "optim CUDA Adam";

using splat::cuda_detail::CheckCuda;
using splat::cuda_detail::DeviceArray;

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
  CheckCuda(cudaSetDevice(device), kWho, "cudaSetDevice");
  DeviceArray<float> p(param, n, kWho);
  DeviceArray<float> g(grad, n, kWho);
  DeviceArray<double> dm(m, n, kWho), dv(v, n, kWho);
  DeviceArray<char> act(active, active != nullptr ? n / static_cast<std::size_t>(width) : 0, kWho);
  const long long count = static_cast<long long>(n);
  AdamKernelDevice<<<static_cast<unsigned>((count + kAdamBlock - 1) / kAdamBlock), kAdamBlock>>>(
      p.get(), g.get(), dm.get(), dv.get(), count, width, act.get(), k);
  CheckCuda(cudaGetLastError(), kWho, "AdamKernelDevice");
  p.Download(param);
  dm.Download(m);
  dv.Download(v);
}

}  // namespace satsplat::optim
