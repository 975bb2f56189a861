#pragma once
// The per-pixel glue of the satellite image formation (image_formation.h) between its renders and its shading:
// A and S from their blends and the backward of that, and the plain copies, sums and fills of its gradient
// planes, as functors of one element (SATSPLAT_HD). The CPU image formation (image_formation.cc) runs them in its
// loops, an executor (image_formation_kernels.h) launches them on a device's buffers: one definition. Plain
// pointers and scalar maths only: no Eigen, every compiler reads it.

#include "splat/pair_math.h"

namespace satsplat::splat::image_formation_detail {

// out[k] = depth[k] / (alpha[k] + eps) (out may be depth): A and S from their blends (kAltitudeAlphaEps).
template <typename T>
struct NormaliseByAlphaFn {
  const T* depth;
  const T* alpha;
  T* out;
  T eps;
  SATSPLAT_HD void operator()(long long k) const { out[k] = depth[k] / (alpha[k] + eps); }
};

// Backward of NormaliseByAlphaFn for the normalised map a_n and the gradient g on it: g / (alpha + eps) on the
// blend and -g a_n / (alpha + eps) on alpha, written (kAdd false; `grad` may be grad_depth: in place) or added
// (kAdd true: losses.h's SurfaceAltitudeBackward).
template <typename T, bool kAdd = false>
struct NormaliseByAlphaBackwardFn {
  const T* normalised;
  const T* alpha;
  const T* grad;
  T* grad_depth;
  T* grad_alpha;
  T eps;
  SATSPLAT_HD void operator()(long long k) const {
    const T inv = T(1) / (alpha[k] + eps);
    const T g = grad[k];
    if constexpr (kAdd) {
      grad_depth[k] += g * inv;
      grad_alpha[k] -= g * normalised[k] * inv;
    } else {
      grad_depth[k] = g * inv;
      grad_alpha[k] = -g * normalised[k] * inv;
    }
  }
};

struct CopyFn {
  const float* src;
  float* dst;
  SATSPLAT_HD void operator()(long long k) const { dst[k] = src[k]; }
};

struct AddFn {
  const float* src;
  float* dst;
  SATSPLAT_HD void operator()(long long k) const { dst[k] += src[k]; }
};

struct FillFn {
  float* dst;
  float value;
  SATSPLAT_HD void operator()(long long k) const { dst[k] = value; }
};

}  // namespace satsplat::splat::image_formation_detail
