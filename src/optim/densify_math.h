#pragma once
// Densification's per-surfel rules (densify.h, GradientDensify): the single definition that the CPU strategy
// (densify.cc) and the device's selection (densify_kernels.h) run, as adam_math.h is for the Adam step. Scalar
// maths only, SATSPLAT_HD.

#include "splat/pair_math.h"

namespace satsplat::optim {

// The densification statistic of one view: |dL/dx| in pixels for a loss that is a mean over `loss_pixels`
// pixels (the mask's weight), as 3DGS's NDC gradient of an image of reference_px x reference_px:
// |sum_pixels dl/dx| / (2 reference_px) = grad_px loss_pixels / (2 reference_px). Independent of the crop.
SATSPLAT_HD_INLINE double ReferenceNdcGrad(double grad_px, double loss_pixels, double reference_px) {
  return grad_px * loss_pixels / (2.0 * reference_px);
}

// What densification does with one surfel.
enum class DensifyChoice : signed char { kPrune = 0, kKeep = 1, kClone = 2, kSplit = 3 };

// DensifyOptions' thresholds that the choice reads, as compared: the logit of prune_opacity and the log of
// split_scale_m (compared with the surfel's logit and log scales as they are: no exp that the host's and the
// device's libraries could round apart at a threshold).
struct DensifyRule {
  double prune_logit = 0, grad_threshold = 0, log_split_scale = 0;
};

// The choice before the growth cap: pruned below the opacity threshold; of the others, a surfel whose mean
// statistic over the views that saw it (seen) exceeds the gradient threshold is a candidate to grow, split when
// its largest scale exceeds split_scale_m, else cloned; the rest are kept.
SATSPLAT_HD_INLINE DensifyChoice DensifyCandidate(float opacity_logit, float log_scale0, float log_scale1,
                                                  double grad_sum, int seen, const DensifyRule& r) {
  if (static_cast<double>(opacity_logit) < r.prune_logit) return DensifyChoice::kPrune;
  const double grad = seen > 0 ? grad_sum / seen : 0.0;
  if (!(grad > r.grad_threshold)) return DensifyChoice::kKeep;
  const float largest = log_scale0 > log_scale1 ? log_scale0 : log_scale1;
  return static_cast<double>(largest) > r.log_split_scale ? DensifyChoice::kSplit : DensifyChoice::kClone;
}

SATSPLAT_HD_INLINE bool IsGrowthCandidate(DensifyChoice c) {
  return c == DensifyChoice::kClone || c == DensifyChoice::kSplit;
}

// The growth cap over n surfels: candidates grow in index order while the count stays under `cap`, i.e. a
// candidate grows when n + (the candidates before it) < cap (those before it all grew until the cap was reached,
// and none after); a candidate beyond the cap is kept.
SATSPLAT_HD_INLINE DensifyChoice DensifyWithCap(DensifyChoice c, long long candidates_before, long long n,
                                                long long cap) {
  if (IsGrowthCandidate(c) && !(n + candidates_before < cap)) return DensifyChoice::kKeep;
  return c;
}

// Each of the two surfels' opacities after a clone or split is clamped to [kSplitOpacityClamp, 1 -
// kSplitOpacityClamp] before its logit is taken, so that the logit stays finite. Ours: 1e-6.
inline constexpr double kSplitOpacityClamp = 1e-6;

// The logit of the opacity of each of the pair that replaces a surfel of logit `logit`: 1 - sqrt(1 - alpha)
// (model.h, SplitOpacity: the pair blends like the original along a ray), clamped.
SATSPLAT_HD_INLINE float PairLogit(float logit) {
  const double alpha = 1.0 / (1.0 + exp(-static_cast<double>(logit)));
  const double rest = 1.0 - alpha;
  double pair = 1.0 - splat::MathSqrt(rest > 0.0 ? rest : 0.0);
  pair = pair < kSplitOpacityClamp       ? kSplitOpacityClamp
         : pair > 1 - kSplitOpacityClamp ? 1 - kSplitOpacityClamp
                                         : pair;
  return static_cast<float>(log(pair / (1.0 - pair)));
}

// The offset of a split child from its parent: u and v standard normal draws along the parent's two tangent axes
// (the first two columns of the rotation of the normalised quaternion (w, x, y, z)), times its two scales.
SATSPLAT_HD_INLINE void SplitOffset(const float quat[4], const float log_scales[2], double u, double v,
                                    float offset[3]) {
  double w = quat[0], x = quat[1], y = quat[2], z = quat[3];
  const double n = splat::MathSqrt(x * x + y * y + z * z + w * w);
  w /= n, x /= n, y /= n, z /= n;
  const double tx = 2 * x, ty = 2 * y, tz = 2 * z;
  const double twy = ty * w, twz = tz * w, txx = tx * x, txy = ty * x, txz = tz * x, tyy = ty * y, tyz = tz * y,
               tzz = tz * z, twx = tx * w;
  const double c0[3] = {1 - (tyy + tzz), txy + twz, txz - twy};  // the rotation's first column
  const double c1[3] = {txy - twz, 1 - (txx + tzz), tyz + twx};  // and its second
  const double s0 = exp(static_cast<double>(log_scales[0])), s1 = exp(static_cast<double>(log_scales[1]));
  for (int k = 0; k < 3; ++k) offset[k] = static_cast<float>(c0[k] * s0 * u + c1[k] * s1 * v);
}

}  // namespace satsplat::optim
