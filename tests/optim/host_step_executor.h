#pragma once
// The executor of resident_step.h on the host: host_raster_executor.h (the element kernels, the buffers, the CPU
// rasterizer and shading behind the render calls) with the losses' and densification's sequences of
// loss_kernels.h and densify_kernels.h run on it, the code the device's executor runs.
#include <cstring>

#include "optim/densify_kernels.h"
#include "optim/loss_kernels.h"
#include "splat/host_raster_executor.h"

namespace satsplat::optim::testing {

class HostStepExecutor : public splat::testing::HostRasterExecutor {
 public:
  double ImageLoss(const float* pred, const float* target, const float* mask, int channels, int height, int width,
                   double lambda_ssim, float* grad) {
    return kernels::ImageLossOn(*this, pred, target, mask, channels, height, width, lambda_ssim, grad);
  }
  double PerPixelMean(kernels::PerPixelLoss kind, const float* input, const float* mask, int channels, int height,
                      int width, float* grad) {
    return kernels::PerPixelMeanOn(*this, kind, input, mask, channels, height, width, grad);
  }
  double OpacityEntropy(const float* logits, std::size_t n, float* grad) {
    return kernels::OpacityEntropyOn(*this, logits, n, grad);
  }
  double PearsonDepth(const float* rendered, const float* mono, const float* mask, int height, int width,
                      float* grad) {
    return kernels::PearsonDepthOn(*this, rendered, mono, mask, height, width, grad);
  }
  double NormalConsistency(const float* blend, const float* alpha, const float* altitude, const float* mask,
                           int height, int width, const NormalCoeffs& g, float* grad_normal, float* grad_alpha,
                           float* grad_altitude) {
    return kernels::NormalConsistencyOn(*this, blend, alpha, altitude, mask, height, width, g, grad_normal,
                                        grad_alpha, grad_altitude);
  }
  kernels::DensifyPlanCounts DensifyPlan(long long n, const float* opacity_logits, const float* log_scales,
                                         const double* grad_sum, const int* seen, const DensifyRule& rule,
                                         long long cap, signed char* choice, int* flags, long long* positions,
                                         int* source_of) {
    return kernels::DensifyPlanOn(*this, n, opacity_logits, log_scales, grad_sum, seen, rule, cap, choice, flags,
                                  positions, source_of);
  }
  void Copy(void* dst, const void* src, std::size_t bytes) {
    if (bytes > 0) std::memcpy(dst, src, bytes);
  }
};

}  // namespace satsplat::optim::testing
