#pragma once
// The training step's per-element glue between its renders, losses and optimiser steps (trainer.cc,
// geometry_terms.cc, multiscale.cc), as functors of one element (SATSPLAT_HD): the device-resident step
// (resident_step.h) launches them on its buffers, and the CPU's loops run the same arithmetic. Plain pointers and
// scalar maths only: no Eigen, every compiler reads it.

#include "optim/adam_math.h"
#include "optim/densify_kernels.h"
#include "splat/pair_math.h"

namespace satsplat::optim::step_kernels {

// dst[k] = value.
template <typename T>
struct Fill {
  T* dst;
  T value;
  SATSPLAT_HD void operator()(long long k) const { dst[k] = value; }
};

// v = T(v s), s in double (the trainer's Scale of a loss gradient by its weight).
struct Scale {
  float* v;
  double s;
  SATSPLAT_HD void operator()(long long k) const { v[k] = static_cast<float>(static_cast<double>(v[k]) * s); }
};

// dst += T(w src), w in double (GeometryTermsOnOutputs' weighted gradients).
struct WeightedAdd {
  float* dst;
  const float* src;
  double w;
  SATSPLAT_HD void operator()(long long k) const { dst[k] += static_cast<float>(w * static_cast<double>(src[k])); }
};

// The depth prior's view depth from the altitude map: t = c0 (col - bx) + c1 (row - by) + c2 A, in double.
struct ViewDepth {
  const float* altitude;
  float* depth;
  int width;
  double c0, c1, c2, bx, by;
  SATSPLAT_HD void operator()(long long k) const {
    const long long row = k / width, col = k % width;
    depth[k] = static_cast<float>(c0 * (static_cast<double>(col) - bx) + c1 * (static_cast<double>(row) - by) +
                                  c2 * static_cast<double>(altitude[k]));
  }
};

// Psnr's terms (trainer.h): m (clamp(a) - b)^2 per value of `planes` planes (mask m per pixel; null: 1), 0 where
// m <= 0; and the mask's weights (m > 0 ? m : 0) per pixel into `weights` (when not null).
struct SquaredError {
  const float* a;
  const float* b;
  const float* mask;
  long long plane;
  double* out;
  SATSPLAT_HD void operator()(long long i) const {
    const double m = mask != nullptr ? static_cast<double>(mask[i % plane]) : 1.0;
    if (m <= 0) {
      out[i] = 0.0;
      return;
    }
    const float x = a[i] < 0.0f ? 0.0f : (a[i] > 1.0f ? 1.0f : a[i]);
    const double d = static_cast<double>(x) - static_cast<double>(b[i]);
    out[i] = m * d * d;
  }
};
struct MaskWeight {
  const float* mask;
  double* out;
  SATSPLAT_HD void operator()(long long i) const { out[i] = mask[i] > 0 ? static_cast<double>(mask[i]) : 0.0; }
};

// The surfel gradients of n surfels in splat::Surfels' layout (densify_kernels.h's arrays).
using GradRows = kernels::SurfelArrays;

// reached[i] = any of surfel i's gradients is non-zero (optim::ReachedSurfels).
struct Reached {
  GradRows g;
  char* reached;
  SATSPLAT_HD void operator()(long long i) const {
    bool any = g.opacity_logits[i] != 0.0f;
    for (int j = 0; j < 3; ++j) any = any || g.means[3 * i + j] != 0.0f;
    for (int j = 0; j < 4; ++j) any = any || g.quats[4 * i + j] != 0.0f;
    for (int j = 0; j < 2; ++j) any = any || g.log_scales[2 * i + j] != 0.0f;
    for (int j = 0; j < g.channels; ++j) any = any || g.features[g.channels * i + j] != 0.0f;
    reached[i] = any ? 1 : 0;
  }
};

// grad[i] += w go[i] where reached[i] (null: every surfel), in float (AddReachedOpacityEntropy).
struct AddWhereReached {
  float* grad;
  const float* go;
  const char* reached;
  float w;
  SATSPLAT_HD void operator()(long long i) const {
    if (reached == nullptr || reached[i] != 0) grad[i] += w * go[i];
  }
};

// v = min(max(v, 0), 1): the albedo stays physical.
struct ClampUnit {
  float* v;
  SATSPLAT_HD void operator()(long long k) const { v[k] = v[k] < 0.0f ? 0.0f : (v[k] > 1.0f ? 1.0f : v[k]); }
};

// AdamKernel's element step over rows of `width` (active null: every row; else only rows with active[r] != 0).
struct AdamStep {
  float* param;
  const float* grad;
  double* m;
  double* v;
  int width;
  const char* active;
  AdamStepConstants k;
  SATSPLAT_HD void operator()(long long i) const {
    if (active != nullptr && active[i / width] == 0) return;
    AdamElement(param + i, static_cast<double>(grad[i]), m + i, v + i, k);
  }
};

// out[i] = the altitude (z) of surfel i, in double (the mean altitude of the novel cameras' targets).
struct MeanZTerm {
  const float* means;
  double* out;
  SATSPLAT_HD void operator()(long long i) const { out[i] = static_cast<double>(means[3 * i + 2]); }
};

// Without shadows the image is the rendered albedo under the view's colour correction, R = C a + c (trainer.cc,
// CorrectedAlbedo), per pixel of `plane` pixels (albedo: the first 3 planes of the features).
struct CorrectedAlbedo {
  const float* albedo;
  float* out;
  long long plane;
  double gain[9], bias[3];
  SATSPLAT_HD void operator()(long long p) const {
    const double a0 = albedo[p], a1 = albedo[plane + p], a2 = albedo[2 * plane + p];
    for (int c = 0; c < 3; ++c) {
      out[c * plane + p] =
          static_cast<float>(gain[3 * c] * a0 + gain[3 * c + 1] * a1 + gain[3 * c + 2] * a2 + bias[c]);
    }
  }
};

// Its backward for dL/dR: dL/da = C^T d into the first 3 planes of grad_albedo, and per pixel the 12 terms of the
// view's sums (d a^T row-major, then d) into terms[12 p ...].
struct CorrectedAlbedoBackward {
  const float* albedo;
  const float* grad;
  float* grad_albedo;
  double* terms;
  long long plane;
  double gain[9];
  SATSPLAT_HD void operator()(long long p) const {
    const double a[3] = {albedo[p], albedo[plane + p], albedo[2 * plane + p]};
    const double d[3] = {grad[p], grad[plane + p], grad[2 * plane + p]};
    for (int c = 0; c < 3; ++c) {
      grad_albedo[c * plane + p] = static_cast<float>(gain[c] * d[0] + gain[3 + c] * d[1] + gain[6 + c] * d[2]);
      for (int j = 0; j < 3; ++j) terms[12 * p + 3 * c + j] = d[c] * a[j];
      terms[12 * p + 9 + c] = d[c];
    }
  }
};

// column `k` of a (rows x width) row-major array into out (rows), for per-component sums.
struct Column {
  const double* in;
  double* out;
  int width, k;
  SATSPLAT_HD void operator()(long long r) const { out[r] = in[r * width + k]; }
};

}  // namespace satsplat::optim::step_kernels
