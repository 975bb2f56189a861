#pragma once
// Losses of the geometric optimisation (paper section "Loss functions and optimization"; 2DGS; EOGS), each as
// value + gradient with respect to its inputs. Pure functions on rasterizer outputs (splat::Image, C x H x W);
// the training loop chains them into splat's backward.
//
// Conventions for every function here:
// - the value is a mean over the valid pixels (or surfels), so weights do not depend on the image size (the
//   paper writes sums; its weights are read as weights of means, which is how 3DGS/2DGS implement theirs);
// - `grad*` outputs are resized and OVERWRITTEN (not accumulated) with dValue/dInput; pass nullptr to skip;
// - `mask` (1 x H x W, optional, nullptr = all valid) weights each pixel (<= 0 excluded, 1 included, values in
//   between weight the pixel in the mean); a mean over no valid pixel is 0 with a zero gradient (Pearson: 1);
// - shapes are checked and a mismatch throws satsplat::Error;
// - T is float or double (tests check gradients against central finite differences in double). Sums are
//   accumulated in double whatever T is.

#include <Eigen/Core>
#include <type_traits>

#include "optim/loss_math.h"
#include "splat/camera.h"
#include "splat/surfels.h"

namespace satsplat::optim {

template <typename T>
using Image = splat::Image<T>;
// Optional inputs and outputs (masks, gradients) do not take part in deducing T, so that nullptr can be passed.
template <typename U>
using NonDeduced = std::type_identity_t<U>;

// SSIM weight of the image loss, lambda_ssim (paper eq. loss_img: L_img = (1 - l) L1 + l L_ssim; paper
// Implementation: lambda_ssim = 0.2, as 3DGS).
inline constexpr double kLambdaSsim = 0.2;
// The SSIM window and constants, the entropy clamp and the Pearson loss's variance floor (kSsimWindow, kSsimSigma,
// kSsimC1, kSsimC2, kEntropyEps, kPearsonVarianceFloor) are in loss_math.h, with the per-pixel maths the CPU and
// the device share.
// Loss weights of the geometric optimisation stage (paper Implementation section: lambda_img = 1.0,
// lambda_depth = 0.05, lambda_ssim = 0.2, lambda_ent = 0.05, lambda_shadow = 0.01, lambda_norm = lambda_dist =
// 0.05) and of the extra multi-scale refinement step L_refine = l_dist L_dist + l_norm L_norm + l_ent L_ent
// (paper section multiscale; the Implementation section gives no separate values, so the stage's own 0.05).
// L_total = img L_img + depth L_depth + ent L_ent + shadow L_shadow + norm L_norm + dist L_dist (paper
// eqs. loss_img, loss_reg).
struct LossWeights {
  double img = 1.0;
  double depth = 0.05;
  double ssim = kLambdaSsim;  // inside L_img, so in [0, 1]
  double ent = 0.05;
  double shadow = 0.01;
  double norm = 0.05;
  double dist = 0.05;
  double refine_dist = 0.05;
  double refine_norm = 0.05;
  double refine_ent = 0.05;

  // Throws satsplat::Error for a negative or non-finite weight, or ssim > 1.
  void Check() const;
};

// Mean absolute difference over channels and valid pixels. The gradient at an exact tie (pred == target) is 0.
template <typename T>
double L1Loss(const Image<T>& pred, const Image<T>& target, const NonDeduced<Image<T>>* mask,
              NonDeduced<Image<T>>* grad);

// 1 - mean SSIM (per channel, Gaussian window, truncated and renormalised at the borders: see the .cc). The
// mask weights the SSIM map; masked-out pixels still enter the windows of their valid neighbours (and receive
// gradient through them).
template <typename T>
double SsimLoss(const Image<T>& pred, const Image<T>& target, const NonDeduced<Image<T>>* mask,
                NonDeduced<Image<T>>* grad);

// The SSIM map itself (C x H x W, per channel, same window and borders as SsimLoss): for tests and quicklooks.
template <typename T>
Image<T> SsimMap(const Image<T>& pred, const Image<T>& target);

// (1 - lambda_ssim) L1 + lambda_ssim (1 - SSIM). lambda_ssim in [0, 1] (throws otherwise).
template <typename T>
double ImageLoss(const Image<T>& pred, const Image<T>& target, const NonDeduced<Image<T>>* mask,
                 double lambda_ssim, NonDeduced<Image<T>>* grad);

// Shadow entropy (paper eq. loss_shadow; EOGS): mean over pixels (and channels) of
// H(V) = -(V log V + (1 - V) log(1 - V)), V clamped to [kEntropyEps, 1 - kEntropyEps] for the logarithms.
template <typename T>
double ShadowEntropyLoss(const Image<T>& visibility, const NonDeduced<Image<T>>* mask, NonDeduced<Image<T>>* grad);

// Opacity entropy (paper section multiscale, L_ent): mean over surfels of H(sigmoid(logit)), pushing opacities
// to 0 or 1. Computed from the logit in a stable form (no clamp needed): dH/dlogit = -logit o (1 - o). An empty
// vector gives 0.
template <typename T>
double OpacityEntropyLoss(const Eigen::Matrix<T, Eigen::Dynamic, 1>& opacity_logits,
                          NonDeduced<Eigen::Matrix<T, Eigen::Dynamic, 1>>* grad);

// Distortion (2DGS): mean over pixels of the rasterizer's distortion map (sum_ij w_i w_j (z_i - z_j)^2).
template <typename T>
double DistortionLoss(const Image<T>& distortion, const NonDeduced<Image<T>>* mask, NonDeduced<Image<T>>* grad);

// Normal consistency (2DGS): mean over pixels of sum_i w_i (1 - n_i . N) = alpha - n_blend . N, where n_blend is
// the rasterizer's blended normal (3 x H x W, camera-facing), alpha its alpha (1 x H x W), and N the unit normal
// of the surface given by the altitude map A (1 x H x W) under the affine camera (W, b): the 3D point of pixel x
// is p(x) = [W; e_z^T]^-1 [x - b; A(x)], N = normalised (dp/dcol x dp/drow) by central differences (one-sided at
// the border; a dimension of one pixel has a zero difference), oriented to face the camera (N . d < 0,
// d = camera.ViewDirection()). Gradients reach n_blend, alpha and A (through the differences of neighbours).
// A is used as given: the rasterizer's A is not divided by alpha, pass A / alpha for a normalised map.
// The images must be camera.height x camera.width; throws satsplat::Error for a camera whose W is not finite
// or does not see altitude (W's 2x2 x-y block singular: a horizontal view direction).
template <typename T>
double NormalConsistencyLoss(const Image<T>& normal_blend, const Image<T>& alpha, const Image<T>& altitude,
                             const splat::AffineCamera& camera, const NonDeduced<Image<T>>* mask,
                             NonDeduced<Image<T>>* grad_normal, NonDeduced<Image<T>>* grad_alpha,
                             NonDeduced<Image<T>>* grad_altitude);

// The camera's part of NormalConsistencyLoss's surface normal (loss_math.h's NormalCoeffs): throws
// satsplat::Error naming `function` for a camera whose W is not finite or does not see altitude.
NormalCoeffs NormalGeometryOf(const char* function, const splat::AffineCamera& camera);

// The normal map N of NormalConsistencyLoss (3 x H x W, unit, camera-facing) from an altitude map.
template <typename T>
Image<T> SurfaceNormalsFromAltitude(const Image<T>& altitude, const splat::AffineCamera& camera);

// The altitude of the rendered surface, A = blend / (alpha + splat::kAltitudeAlphaEps) per pixel, from the
// rasterizer's blended altitude (sum w_i z_i) and alpha: the map the normal and depth terms read, as the shadow
// test does (splat/image_formation.h). Backward: adds g / (alpha + eps) to *grad_blend and -g A / (alpha + eps)
// to *grad_alpha (ACCUMULATED, unlike the losses; both sized like alpha) for the gradient g on A.
template <typename T>
Image<T> SurfaceAltitude(const Image<T>& blend, const Image<T>& alpha);
template <typename T>
void SurfaceAltitudeBackward(const Image<T>& surface_altitude, const Image<T>& alpha, const Image<T>& grad,
                             NonDeduced<Image<T>>* grad_blend, NonDeduced<Image<T>>* grad_alpha);

// Pearson depth loss (paper eq. pearson_depth): 1 - corr(D_render, D_mono) over the valid pixels, with the mask
// as weights (weighted means and sums). In [0, 2]; 1 with a zero gradient when either map is constant over the
// valid pixels (weighted variance <= kPearsonVarianceFloor) or no pixel is valid. Single-channel maps.
template <typename T>
double PearsonDepthLoss(const Image<T>& rendered, const Image<T>& mono, const NonDeduced<Image<T>>* mask,
                        NonDeduced<Image<T>>* grad);

}  // namespace satsplat::optim
