// The CUDA executor of loss_kernels.h (losses_cuda_kernels.h): one thread per element for each kernel, the sums
// as per-row block trees added on the host in row order, the scratch buffers kept across calls.
#include <cuda_runtime.h>

#include <cstddef>
#include <vector>

#include "optim/loss_kernels.h"
#include "optim/losses_cuda_kernels.h"
#include "splat/cuda_array.cuh"

namespace satsplat::optim::cuda_detail {

namespace {

constexpr const char* kWho = "optim CUDA losses";
constexpr int kThreads = 256;  // per block of the element kernels and of the row sums

using splat::cuda_detail::CheckCuda;
using splat::cuda_detail::DeviceArray;

// A device buffer that grows to the largest size asked of it.
template <typename T>
class Growing {
 public:
  Growing() = default;
  ~Growing() {
    if (ptr_ != nullptr) cudaFree(ptr_);
  }
  Growing(const Growing&) = delete;
  Growing& operator=(const Growing&) = delete;
  T* Get(std::size_t count) {
    if (count > size_) {
      if (ptr_ != nullptr) cudaFree(ptr_);
      ptr_ = nullptr;
      size_ = 0;
      CheckCuda(cudaMalloc(&ptr_, count * sizeof(T)), kWho, "cudaMalloc");
      size_ = count;
    }
    return ptr_;
  }

 private:
  T* ptr_ = nullptr;
  std::size_t size_ = 0;
};

template <class F>
__global__ void ForEachKernel(long long n, F f) {
  const long long i = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i < n) f(i);
}

// One block per row of `width` values (the last row of n may be short): a strided sum per thread, then a tree
// over the block: the same shape, so the same rounding, on every run.
__global__ void RowSumsKernel(const double* values, long long n, long long width, double* row_sums) {
  __shared__ double part[kThreads];
  const long long begin = static_cast<long long>(blockIdx.x) * width;
  const long long end = begin + width < n ? begin + width : n;
  double acc = 0;
  for (long long i = begin + threadIdx.x; i < end; i += kThreads) acc += values[i];
  part[threadIdx.x] = acc;
  __syncthreads();
  for (int stride = kThreads / 2; stride > 0; stride /= 2) {
    if (static_cast<int>(threadIdx.x) < stride) part[threadIdx.x] += part[threadIdx.x + stride];
    __syncthreads();
  }
  if (threadIdx.x == 0) row_sums[blockIdx.x] = part[0];
}

}  // namespace

struct LossWorkspace::Buffers {
  Growing<double> values, row_sums;
  Growing<float> planes, grads, filter;
  std::vector<double> host_row_sums;
};

LossWorkspace::LossWorkspace() : buffers_(new Buffers) {}
LossWorkspace::~LossWorkspace() { delete buffers_; }

namespace {

// loss_kernels.h's executor on the current device.
class DeviceExecutor {
 public:
  explicit DeviceExecutor(LossWorkspace& ws) : b_(ws.buffers()) {}

  template <class F>
  void Launch(long long n, const F& f) {
    if (n <= 0) return;
    ForEachKernel<<<static_cast<unsigned>((n + kThreads - 1) / kThreads), kThreads>>>(n, f);
    CheckCuda(cudaGetLastError(), kWho, "ForEachKernel");
  }
  double Sum(const double* values, long long n, long long width) {
    if (n <= 0) return 0.0;
    const long long rows = (n + width - 1) / width;
    double* sums = b_.row_sums.Get(static_cast<std::size_t>(rows));
    RowSumsKernel<<<static_cast<unsigned>(rows), kThreads>>>(values, n, width, sums);
    CheckCuda(cudaGetLastError(), kWho, "RowSumsKernel");
    b_.host_row_sums.resize(static_cast<std::size_t>(rows));
    CheckCuda(cudaMemcpy(b_.host_row_sums.data(), sums, static_cast<std::size_t>(rows) * sizeof(double),
                         cudaMemcpyDeviceToHost),
              kWho, "cudaMemcpy of the row sums");
    double total = 0.0;
    for (const double v : b_.host_row_sums) total += v;
    return total;
  }
  double* Values(std::size_t n) { return b_.values.Get(n); }
  float* Planes(std::size_t n) { return b_.planes.Get(n); }
  float* Grads(std::size_t n) { return b_.grads.Get(n); }
  float* Filter(std::size_t n) { return b_.filter.Get(n); }
  void Upload(float* dst, const float* host, std::size_t n) {
    CheckCuda(cudaMemcpy(dst, host, n * sizeof(float), cudaMemcpyHostToDevice), kWho, "cudaMemcpy to device");
  }
  void Zero(float* p, std::size_t n) {
    if (n > 0) CheckCuda(cudaMemset(p, 0, n * sizeof(float)), kWho, "cudaMemset");
  }

 private:
  LossWorkspace::Buffers& b_;
};

std::size_t Plane(int height, int width) { return static_cast<std::size_t>(height) * width; }

}  // namespace

double ImageLossOnDevice(LossWorkspace& ws, const float* pred, const float* target, const float* mask,
                         int channels, int height, int width, double lambda_ssim, float* grad) {
  DeviceExecutor e(ws);
  return kernels::ImageLossOn(e, pred, target, mask, channels, height, width, lambda_ssim, grad);
}

double PerPixelMeanOnDevice(LossWorkspace& ws, PerPixelLoss kind, const float* input, const float* mask,
                            int channels, int height, int width, float* grad) {
  DeviceExecutor e(ws);
  return kernels::PerPixelMeanOn(e, kind, input, mask, channels, height, width, grad);
}

double OpacityEntropyOnDevice(LossWorkspace& ws, const float* logits, std::size_t n, float* grad) {
  DeviceExecutor e(ws);
  return kernels::OpacityEntropyOn(e, logits, n, grad);
}

double PearsonDepthOnDevice(LossWorkspace& ws, const float* rendered, const float* mono, const float* mask,
                            int height, int width, float* grad) {
  DeviceExecutor e(ws);
  return kernels::PearsonDepthOn(e, rendered, mono, mask, height, width, grad);
}

double NormalConsistencyOnDevice(LossWorkspace& ws, const float* blend, const float* alpha, const float* altitude,
                                 const float* mask, int height, int width, const NormalCoeffs& g,
                                 float* grad_normal, float* grad_alpha, float* grad_altitude) {
  DeviceExecutor e(ws);
  return kernels::NormalConsistencyOn(e, blend, alpha, altitude, mask, height, width, g, grad_normal, grad_alpha,
                                      grad_altitude);
}

double ImageLossFromHost(const float* pred, const float* target, const float* mask, int channels, int height,
                         int width, double lambda_ssim, float* grad) {
  const std::size_t n = Plane(height, width) * channels;
  DeviceArray<float> p(pred, n, kWho), t(target, n, kWho), m(mask, Plane(height, width), kWho);
  DeviceArray<float> g(grad != nullptr ? n : 0, kWho);
  LossWorkspace ws;
  const double loss = ImageLossOnDevice(ws, p.get(), t.get(), m.get(), channels, height, width, lambda_ssim,
                                        grad != nullptr ? g.get() : nullptr);
  if (grad != nullptr) g.Download(grad);
  return loss;
}

double PerPixelMeanFromHost(PerPixelLoss kind, const float* input, const float* mask, int channels, int height,
                            int width, float* grad) {
  const std::size_t n = Plane(height, width) * channels;
  DeviceArray<float> in(input, n, kWho), m(mask, Plane(height, width), kWho);
  DeviceArray<float> g(grad != nullptr ? n : 0, kWho);
  LossWorkspace ws;
  const double loss = PerPixelMeanOnDevice(ws, kind, in.get(), m.get(), channels, height, width,
                                           grad != nullptr ? g.get() : nullptr);
  if (grad != nullptr) g.Download(grad);
  return loss;
}

double OpacityEntropyFromHost(const float* logits, std::size_t n, float* grad) {
  DeviceArray<float> l(logits, n, kWho);
  DeviceArray<float> g(grad != nullptr ? n : 0, kWho);
  LossWorkspace ws;
  const double loss = OpacityEntropyOnDevice(ws, l.get(), n, grad != nullptr ? g.get() : nullptr);
  if (grad != nullptr) g.Download(grad);
  return loss;
}

double PearsonDepthFromHost(const float* rendered, const float* mono, const float* mask, int height, int width,
                            float* grad) {
  const std::size_t n = Plane(height, width);
  DeviceArray<float> r(rendered, n, kWho), mo(mono, n, kWho), m(mask, n, kWho);
  DeviceArray<float> g(grad != nullptr ? n : 0, kWho);
  LossWorkspace ws;
  const double loss =
      PearsonDepthOnDevice(ws, r.get(), mo.get(), m.get(), height, width, grad != nullptr ? g.get() : nullptr);
  if (grad != nullptr) g.Download(grad);
  return loss;
}

double NormalConsistencyFromHost(const float* blend, const float* alpha, const float* altitude, const float* mask,
                                 int height, int width, const NormalCoeffs& g, float* grad_normal,
                                 float* grad_alpha, float* grad_altitude) {
  const std::size_t n = Plane(height, width);
  DeviceArray<float> b(blend, 3 * n, kWho), a(alpha, n, kWho), alt(altitude, n, kWho), m(mask, n, kWho);
  DeviceArray<float> gn(grad_normal != nullptr ? 3 * n : 0, kWho), ga(grad_alpha != nullptr ? n : 0, kWho),
      galt(grad_altitude != nullptr ? n : 0, kWho);
  LossWorkspace ws;
  const double loss = NormalConsistencyOnDevice(
      ws, b.get(), a.get(), alt.get(), m.get(), height, width, g, grad_normal != nullptr ? gn.get() : nullptr,
      grad_alpha != nullptr ? ga.get() : nullptr, grad_altitude != nullptr ? galt.get() : nullptr);
  if (grad_normal != nullptr) gn.Download(grad_normal);
  if (grad_alpha != nullptr) ga.Download(grad_alpha);
  if (grad_altitude != nullptr) galt.Download(grad_altitude);
  return loss;
}

}  // namespace satsplat::optim::cuda_detail
