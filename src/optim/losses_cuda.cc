#include "optim/losses_cuda.h"

#include <cmath>
#include <cstddef>

#include "optim/losses.h"
#include "optim/losses_cuda_kernels.h"
#include "splat/rasterizer_cuda_kernels.h"
#include "util/error.h"

namespace satsplat::optim {

namespace {

void CheckImage(const char* function, const char* what, const Image<float>& image) {
  if (image.channels <= 0 || image.height <= 0 || image.width <= 0 ||
      image.data.size() != static_cast<std::size_t>(image.channels) * image.plane()) {
    Fail("optim::{}: {} is empty or has {} values for shape {}x{}x{}", function, what, image.data.size(),
         image.channels, image.height, image.width);
  }
}

void CheckLike(const char* function, const char* what, const Image<float>& image, int channels,
               const Image<float>& like) {
  if (image.channels != channels || image.height != like.height || image.width != like.width ||
      image.data.size() != static_cast<std::size_t>(channels) * like.plane()) {
    Fail("optim::{}: {} is {}x{}x{}, expected {}x{}x{}", function, what, image.channels, image.height, image.width,
         channels, like.height, like.width);
  }
}

// The mask's plane (null without one), checked against `like`.
const float* MaskOf(const char* function, const Image<float>* mask, const Image<float>& like) {
  if (mask == nullptr) return nullptr;
  CheckLike(function, "mask", *mask, 1, like);
  return mask->data.data();
}

// Shapes *grad like `like` and returns its data (null without a gradient).
float* GradOf(const Image<float>& like, Image<float>* grad) {
  if (grad == nullptr) return nullptr;
  *grad = Image<float>(like.channels, like.height, like.width);
  return grad->data.data();
}

double PerPixelMean(const char* function, cuda_detail::PerPixelLoss kind, int device, const Image<float>& input,
                    const Image<float>* mask, Image<float>* grad) {
  CheckImage(function, "input", input);
  const float* m = MaskOf(function, mask, input);
  splat::cuda_detail::SelectDevice(device);
  return cuda_detail::PerPixelMeanFromHost(kind, input.data.data(), m, input.channels, input.height, input.width,
                                           GradOf(input, grad));
}

}  // namespace

double ImageLossCuda(int device, const Image<float>& pred, const Image<float>& target, const Image<float>* mask,
                     double lambda_ssim, Image<float>* grad) {
  if (!(lambda_ssim >= 0.0 && lambda_ssim <= 1.0)) {
    Fail("optim::ImageLossCuda: lambda_ssim {} not in [0, 1]", lambda_ssim);
  }
  CheckImage("ImageLossCuda", "pred", pred);
  CheckLike("ImageLossCuda", "target", target, pred.channels, pred);
  const float* m = MaskOf("ImageLossCuda", mask, pred);
  splat::cuda_detail::SelectDevice(device);
  return cuda_detail::ImageLossFromHost(pred.data.data(), target.data.data(), m, pred.channels, pred.height,
                                        pred.width, lambda_ssim, GradOf(pred, grad));
}

double ShadowEntropyLossCuda(int device, const Image<float>& visibility, const Image<float>* mask,
                             Image<float>* grad) {
  return PerPixelMean("ShadowEntropyLossCuda", cuda_detail::PerPixelLoss::kShadowEntropy, device, visibility, mask,
                      grad);
}

double DistortionLossCuda(int device, const Image<float>& distortion, const Image<float>* mask,
                          Image<float>* grad) {
  return PerPixelMean("DistortionLossCuda", cuda_detail::PerPixelLoss::kDistortion, device, distortion, mask,
                      grad);
}

double OpacityEntropyLossCuda(int device, const Eigen::VectorXf& opacity_logits, Eigen::VectorXf* grad) {
  for (Eigen::Index i = 0; i < opacity_logits.size(); ++i) {
    if (!std::isfinite(opacity_logits[i])) {
      Fail("optim::OpacityEntropyLossCuda: logit {} is {}", i, opacity_logits[i]);
    }
  }
  if (grad != nullptr) grad->setZero(opacity_logits.size());
  splat::cuda_detail::SelectDevice(device);
  return cuda_detail::OpacityEntropyFromHost(opacity_logits.data(), std::size_t(opacity_logits.size()),
                                             grad != nullptr ? grad->data() : nullptr);
}

double PearsonDepthLossCuda(int device, const Image<float>& rendered, const Image<float>& mono,
                            const Image<float>* mask, Image<float>* grad) {
  CheckImage("PearsonDepthLossCuda", "rendered", rendered);
  CheckLike("PearsonDepthLossCuda", "rendered", rendered, 1, rendered);
  CheckLike("PearsonDepthLossCuda", "mono", mono, 1, rendered);
  const float* m = MaskOf("PearsonDepthLossCuda", mask, rendered);
  splat::cuda_detail::SelectDevice(device);
  return cuda_detail::PearsonDepthFromHost(rendered.data.data(), mono.data.data(), m, rendered.height,
                                           rendered.width, GradOf(rendered, grad));
}

double NormalConsistencyLossCuda(int device, const Image<float>& normal_blend, const Image<float>& alpha,
                                 const Image<float>& altitude, const splat::AffineCamera& camera,
                                 const Image<float>* mask, Image<float>* grad_normal, Image<float>* grad_alpha,
                                 Image<float>* grad_altitude) {
  constexpr const char* kName = "NormalConsistencyLossCuda";
  if (camera.width <= 0 || camera.height <= 0) {
    Fail("optim::{}: camera has an empty image {}x{}", kName, camera.width, camera.height);
  }
  CheckImage(kName, "altitude", altitude);
  if (altitude.channels != 1 || altitude.height != camera.height || altitude.width != camera.width) {
    Fail("optim::{}: altitude is {}x{}x{}, expected 1x{}x{}", kName, altitude.channels, altitude.height,
         altitude.width, camera.height, camera.width);
  }
  CheckLike(kName, "normal_blend", normal_blend, 3, altitude);
  CheckLike(kName, "alpha", alpha, 1, altitude);
  const float* m = MaskOf(kName, mask, altitude);
  const NormalCoeffs g = NormalGeometryOf(kName, camera);
  splat::cuda_detail::SelectDevice(device);
  float* gn = nullptr;
  if (grad_normal != nullptr) gn = GradOf(normal_blend, grad_normal);
  return cuda_detail::NormalConsistencyFromHost(normal_blend.data.data(), alpha.data.data(), altitude.data.data(),
                                                m, altitude.height, altitude.width, g, gn,
                                                GradOf(alpha, grad_alpha), GradOf(altitude, grad_altitude));
}

}  // namespace satsplat::optim
