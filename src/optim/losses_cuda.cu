// The losses' device cores and their parity wrappers (losses_cuda_kernels.h): loss_kernels.h's sequences on the
// CUDA executor (cuda_executor.cuh), whose scratch buffers the workspace keeps across calls.
#include <cuda_runtime.h>

#include <cstddef>
#include <vector>

#include "optim/loss_kernels.h"
#include "optim/losses_cuda_kernels.h"
#include "splat/cuda_array.cuh"
#include "splat/cuda_executor.cuh"

namespace satsplat::optim::cuda_detail {

namespace {

constexpr const char* kWho = "optim CUDA losses";

using splat::cuda_detail::DeviceArray;
using splat::cuda_detail::DeviceExecutor;

}  // namespace

struct LossWorkspace::Buffers {
  DeviceExecutor exec;
};

LossWorkspace::LossWorkspace() : buffers_(new Buffers) {}
LossWorkspace::~LossWorkspace() { delete buffers_; }

namespace {

std::size_t Plane(int height, int width) { return static_cast<std::size_t>(height) * width; }

}  // namespace

double ImageLossOnDevice(LossWorkspace& ws, const float* pred, const float* target, const float* mask,
                         int channels, int height, int width, double lambda_ssim, float* grad) {
  DeviceExecutor& e = ws.buffers().exec;
  return kernels::ImageLossOn(e, pred, target, mask, channels, height, width, lambda_ssim, grad);
}

double PerPixelMeanOnDevice(LossWorkspace& ws, PerPixelLoss kind, const float* input, const float* mask,
                            int channels, int height, int width, float* grad) {
  DeviceExecutor& e = ws.buffers().exec;
  return kernels::PerPixelMeanOn(e, kind, input, mask, channels, height, width, grad);
}

double OpacityEntropyOnDevice(LossWorkspace& ws, const float* logits, std::size_t n, float* grad) {
  DeviceExecutor& e = ws.buffers().exec;
  return kernels::OpacityEntropyOn(e, logits, n, grad);
}

double PearsonDepthOnDevice(LossWorkspace& ws, const float* rendered, const float* mono, const float* mask,
                            int height, int width, float* grad) {
  DeviceExecutor& e = ws.buffers().exec;
  return kernels::PearsonDepthOn(e, rendered, mono, mask, height, width, grad);
}

double NormalConsistencyOnDevice(LossWorkspace& ws, const float* blend, const float* alpha, const float* altitude,
                                 const float* mask, int height, int width, const NormalCoeffs& g,
                                 float* grad_normal, float* grad_alpha, float* grad_altitude) {
  DeviceExecutor& e = ws.buffers().exec;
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
