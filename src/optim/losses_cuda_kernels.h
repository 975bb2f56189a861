#pragma once
// Internal interface between losses_cuda.cc (g++: Images and their checks) and losses_cuda.cu (nvcc: the CUDA
// executor of loss_kernels.h's kernels and sequences). Raw pointers only, so both compilers read it. Two layers:
// the device cores, on buffers already on the current device (what a device-resident training step calls on its
// render outputs), and the host wrappers the parity entry points call (host planes in and out, one upload and one
// download each).
//
// Images, masks and gradients as in loss_kernels.h. Every sum is the sum of per-row sums in row order, each a
// fixed-shape tree over the row: the same value on every run, and the CPU's to rounding (it sums each row in
// order).

#include <cstddef>

#include "optim/loss_kernels.h"

namespace satsplat::optim::cuda_detail {

// Device buffers the cores reuse across calls (grown, never shrunk), allocated on the device current when first
// needed: use a workspace with one device only.
class LossWorkspace {
 public:
  LossWorkspace();
  ~LossWorkspace();
  LossWorkspace(const LossWorkspace&) = delete;
  LossWorkspace& operator=(const LossWorkspace&) = delete;
  struct Buffers;
  Buffers& buffers() { return *buffers_; }

 private:
  Buffers* buffers_;
};

using kernels::PerPixelLoss;

// ---- device cores (pointers on the current device) ----
// ImageLoss: (1 - lambda_ssim) L1 + lambda_ssim (1 - SSIM).
double ImageLossOnDevice(LossWorkspace& ws, const float* pred, const float* target, const float* mask,
                         int channels, int height, int width, double lambda_ssim, float* grad);
// The mean over channels and weighted pixels of f(value) (ShadowEntropyLoss, DistortionLoss).
double PerPixelMeanOnDevice(LossWorkspace& ws, PerPixelLoss kind, const float* input, const float* mask,
                            int channels, int height, int width, float* grad);
// OpacityEntropyLoss over n logits (the caller checks that they are finite).
double OpacityEntropyOnDevice(LossWorkspace& ws, const float* logits, std::size_t n, float* grad);
// PearsonDepthLoss of two single-plane maps.
double PearsonDepthOnDevice(LossWorkspace& ws, const float* rendered, const float* mono, const float* mask,
                            int height, int width, float* grad);

// NormalConsistencyLoss for the camera's coefficients (losses.h, NormalGeometryOf).
double NormalConsistencyOnDevice(LossWorkspace& ws, const float* blend, const float* alpha, const float* altitude,
                                 const float* mask, int height, int width, const NormalCoeffs& g,
                                 float* grad_normal, float* grad_alpha, float* grad_altitude);

// ---- host wrappers (host pointers; the cores on the current device) ----
double ImageLossFromHost(const float* pred, const float* target, const float* mask, int channels, int height,
                         int width, double lambda_ssim, float* grad);
double PerPixelMeanFromHost(PerPixelLoss kind, const float* input, const float* mask, int channels, int height,
                            int width, float* grad);
double OpacityEntropyFromHost(const float* logits, std::size_t n, float* grad);
double PearsonDepthFromHost(const float* rendered, const float* mono, const float* mask, int height, int width,
                            float* grad);
double NormalConsistencyFromHost(const float* blend, const float* alpha, const float* altitude, const float* mask,
                                 int height, int width, const NormalCoeffs& g, float* grad_normal,
                                 float* grad_alpha, float* grad_altitude);

}  // namespace satsplat::optim::cuda_detail
