// The CUDA executor of the resident step (resident_step_cuda.h): splat's CUDA executor for the image formation,
// with the losses' and densification's device cores behind resident_step.h's named calls.
#include "optim/resident_step_cuda.h"

#include <stdexcept>
#include <string>

#include "optim/densify_cuda_kernels.h"
#include "optim/losses_cuda_kernels.h"
#include "splat/raster_executor_cuda.h"
#include "splat/rasterizer_cuda.h"

namespace satsplat::optim {

namespace {

class CudaStepExecutor : public splat::cuda_detail::CudaRasterExecutor {
 public:
  double ImageLoss(const float* pred, const float* target, const float* mask, int channels, int height, int width,
                   double lambda_ssim, float* grad) {
    return cuda_detail::ImageLossOnDevice(ws_, pred, target, mask, channels, height, width, lambda_ssim, grad);
  }
  double PerPixelMean(kernels::PerPixelLoss kind, const float* input, const float* mask, int channels, int height,
                      int width, float* grad) {
    return cuda_detail::PerPixelMeanOnDevice(ws_, kind, input, mask, channels, height, width, grad);
  }
  double OpacityEntropy(const float* logits, std::size_t n, float* grad) {
    return cuda_detail::OpacityEntropyOnDevice(ws_, logits, n, grad);
  }
  double PearsonDepth(const float* rendered, const float* mono, const float* mask, int height, int width,
                      float* grad) {
    return cuda_detail::PearsonDepthOnDevice(ws_, rendered, mono, mask, height, width, grad);
  }
  double NormalConsistency(const float* blend, const float* alpha, const float* altitude, const float* mask,
                           int height, int width, const NormalCoeffs& g, float* grad_normal, float* grad_alpha,
                           float* grad_altitude) {
    return cuda_detail::NormalConsistencyOnDevice(ws_, blend, alpha, altitude, mask, height, width, g, grad_normal,
                                                  grad_alpha, grad_altitude);
  }
  kernels::DensifyPlanCounts DensifyPlan(long long n, const float* opacity_logits, const float* log_scales,
                                         const double* grad_sum, const int* seen, const DensifyRule& rule,
                                         long long cap, signed char* choice, int* flags, long long* positions,
                                         int* source_of) {
    return cuda_detail::DensifyPlanOnDevice(n, opacity_logits, log_scales, grad_sum, seen, rule, cap, choice,
                                            flags, positions, source_of);
  }

 private:
  cuda_detail::LossWorkspace ws_;
};

// ResidentStepOn on the CUDA executor with the device made current before each call (a rank drives one device,
// but other code on its thread may select another).
class CudaResidentStep final : public ResidentStep {
 public:
  CudaResidentStep(int device, const OptimiseOptions& options, double depth_unit_m)
      : device_(device), step_("cuda:" + std::to_string(device), options, depth_unit_m) {}
  // The buffers go back to their own device (the rasterizer's block cache files them under the current one).
  ~CudaResidentStep() override {
    try {
      Select();
    } catch (...) {  // a destructor does not throw; the device's failure surfaced on the calls before
    }
  }
  std::string name() const override { return step_.name(); }
  void Load(const splat::Surfels<float>& s, const std::array<const AdamGroup*, kResidentGroups>& g) override {
    Select();
    step_.Load(s, g);
  }
  void Store(splat::Surfels<float>* s, const std::array<AdamGroup*, kResidentGroups>& g) const override {
    Select();
    step_.Store(s, g);
  }
  int size() const override { return step_.size(); }
  double MeanAltitude() override {
    Select();
    return step_.MeanAltitude();
  }
  ResidentViewResult TrainView(const ResidentViewPlan& plan) override {
    Select();
    return step_.TrainView(plan);
  }
  double AddRefineLoss(const splat::AffineCamera& novel) override {
    Select();
    return step_.AddRefineLoss(novel);
  }
  void ApplySurfelStep(const std::array<const AdamStepConstants*, 5>& k) override {
    Select();
    step_.ApplySurfelStep(k);
  }
  double RefineStep(const splat::AffineCamera& novel, const std::array<AdamStepConstants, 4>& k) override {
    Select();
    return step_.RefineStep(novel, k);
  }
  void DensifyStepEnd(int iteration, bool last_iteration, int initial_surfels, Rng* rng) override {
    Select();
    step_.DensifyStepEnd(iteration, last_iteration, initial_surfels, rng);
  }
  void ResetStats() override {
    Select();
    step_.ResetStats();
  }
  void ForgetViews() override {
    Select();
    step_.ForgetViews();
  }

 private:
  void Select() const { splat::cuda_detail::SelectDevice(device_); }
  int device_;
  ResidentStepOn<CudaStepExecutor> step_;
};

}  // namespace

std::unique_ptr<ResidentStep> MakeCudaResidentStep(int device, const OptimiseOptions& options,
                                                   double depth_unit_m) {
  if (device < 0 || device >= splat::CudaDeviceCount()) {
    throw std::runtime_error("optim::MakeCudaResidentStep: no CUDA device " + std::to_string(device) +
                             " (this process sees " + std::to_string(splat::CudaDeviceCount()) + ")");
  }
  splat::cuda_detail::SelectDevice(device);
  return std::make_unique<CudaResidentStep>(device, options, depth_unit_m);
}

}  // namespace satsplat::optim
