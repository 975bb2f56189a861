#pragma once
// The device losses' kernels and their sequence (losses_cuda.cu), written once for any executor: each kernel is a
// functor over one element (SATSPLAT_HD operator()(i)), each loss a template over an executor that launches
// them, owns the scratch buffers and sums. The CUDA executor (losses_cuda.cu) launches one thread per element;
// a host executor that loops runs the very same code on the CPU, which is how it is tested where no device is
// (tests/optim/loss_kernels_test.cc, against the CPU losses). No CUDA type here: g++ and nvcc both read it.
//
// The executor's interface (E):
//   template <class F> void Launch(long long n, const F& f);   f(i) for i in [0, n)
//   double Sum(const double* values, long long n, long long width);
//       the sum of n values as rows of `width` (the last may be short): per-row sums added in row order
//   double* Values(std::size_t n); float* Planes(std::size_t n); float* Grads(std::size_t n);
//   float* Filter(std::size_t n);   scratch buffers by role, each at least n long, kept until the next call
//                                   for the same role
//   void Upload(float* dst, const float* host, std::size_t n);   host values into a buffer
//   void Zero(float* p, std::size_t n);
//
// Images are `channels` planes of height x width floats (row-major, channel-major); a mask is one such plane
// (null: every pixel weighs 1; a pixel weighs max(mask, 0)); a gradient is written (not accumulated) with the
// input's shape, and null skips it. The arithmetic follows losses.cc operation for operation (the SSIM window's
// float taps in the same order, the same per-pixel maths of loss_math.h); the sums differ from the CPU's only in
// the order within a row.

#include <cstddef>
#include <vector>

#include "optim/loss_math.h"

namespace satsplat::optim::kernels {

SATSPLAT_HD_INLINE double PixelWeight(const float* mask, long long p) {
  if (mask == nullptr) return 1.0;
  const double m = static_cast<double>(mask[p]);
  return m > 0.0 ? m : 0.0;
}

struct MaskWeights {
  const float* mask;
  double* out;
  SATSPLAT_HD void operator()(long long p) const { out[p] = PixelWeight(mask, p); }
};

// ---- per-element means (L1, the shadow entropy, the distortion) ----

struct L1Term {
  SATSPLAT_HD static double Value(double d) { return fabs(d); }
  SATSPLAT_HD static double Derivative(double d) { return AbsDerivative(d); }
};
struct EntropyTerm {
  SATSPLAT_HD static double Value(double v) { return ClampedEntropy(v); }
  SATSPLAT_HD static double Derivative(double v) { return ClampedEntropyDerivative(v); }
};
struct IdentityTerm {
  SATSPLAT_HD static double Value(double v) { return v; }
  SATSPLAT_HD static double Derivative(double) { return 1.0; }
};

// values[i] = m f(x_i) and grad[i] = scale_norm m f'(x_i), x = input - target (target null: the input), m the
// weight of element i's pixel; elements of weight 0 add 0 and get a zero gradient.
template <typename Term>
struct PerElement {
  const float* input;
  const float* target;
  const float* mask;
  long long plane;
  double scale_norm;
  double* values;
  float* grad;
  SATSPLAT_HD void operator()(long long i) const {
    const double m = PixelWeight(mask, i % plane);
    double x = static_cast<double>(input[i]);
    if (target != nullptr) x -= static_cast<double>(target[i]);
    values[i] = m > 0.0 ? m * Term::Value(x) : 0.0;
    if (grad != nullptr) grad[i] = m > 0.0 ? static_cast<float>(Term::Derivative(x) * scale_norm * m) : 0.0f;
  }
};

// ---- SSIM (losses.cc, "SSIM": the window truncated and renormalised at the borders, G = diag(1/Z) G0) ----

struct FilterView {
  const float* taps;       // kSsimWindow values, tap k at taps[k + kSsimRadius]
  const float* inv_z_row;  // height values
  const float* inv_z_col;  // width values
};

// The row pass of kMaps planes: dst_j = sum_k taps[k] src_j[col + k], the taps inside the row added from the
// lowest k up (the CPU's ConvolveRow). kMoments: the five planes x, y, x^2, y^2, xy formed from x and y; else
// kMaps planes of x.
template <int kMaps, bool kMoments>
struct RowPass {
  const float* x;
  const float* y;
  int height, width;
  FilterView f;
  float* dst;
  SATSPLAT_HD void operator()(long long p) const {
    const long long plane = static_cast<long long>(height) * width;
    const int col = static_cast<int>(p % width);
    const long long row0 = p - col;
    const int reach = kSsimRadius < width - 1 ? kSsimRadius : width - 1;
    float acc[kMaps];
    for (int j = 0; j < kMaps; ++j) acc[j] = 0.0f;
    for (int k = -reach; k <= reach; ++k) {
      const int c = col + k;
      if (c < 0 || c >= width) continue;
      const float t = f.taps[k + kSsimRadius];
      if (kMoments) {
        const float xv = x[row0 + c], yv = y[row0 + c];
        acc[0] += t * xv;
        acc[1] += t * yv;
        acc[2] += t * (xv * xv);
        acc[3] += t * (yv * yv);
        acc[4] += t * (xv * yv);
      } else {
        for (int j = 0; j < kMaps; ++j) acc[j] += t * x[j * plane + row0 + c];
      }
    }
    for (int j = 0; j < kMaps; ++j) dst[j * plane + p] = acc[j];
  }
};

// The column pass at pixel (row, col) of kMaps planes: acc_j = sum_k taps[k] planes_j[row + k][col] over the
// window inside the image, from the lowest k up (the CPU's ConvolveColumn).
template <int kMaps>
SATSPLAT_HD_INLINE void ColumnSums(const float* planes, int height, int width, const float* taps, int row, int col,
                                   float acc[kMaps]) {
  const long long plane = static_cast<long long>(height) * width;
  const int lo = -kSsimRadius > -row ? -kSsimRadius : -row;
  const int hi = kSsimRadius < height - 1 - row ? kSsimRadius : height - 1 - row;
  for (int j = 0; j < kMaps; ++j) acc[j] = 0.0f;
  for (int k = lo; k <= hi; ++k) {
    const float t = taps[k + kSsimRadius];
    const long long q = static_cast<long long>(row + k) * width + col;
    for (int j = 0; j < kMaps; ++j) acc[j] += t * planes[j * plane + q];
  }
}

// The column pass of the five row-passed moments, scaled by 1/Z (G); the pixel's SSIM times its weight into
// values[p]; with `grads`, dLoss/d(mx, exx, exy) = dloss_scale m dSSIM/d(.) scaled by 1/Z, the input of G^T's
// row pass (the CPU's SsimChannel::Forward, then BackwardAccumulate's first pass).
struct SsimColumn {
  const float* moments;
  int height, width;
  FilterView f;
  const float* mask;
  double dloss_scale;
  double* values;
  float* grads;
  SATSPLAT_HD void operator()(long long p) const {
    const long long plane = static_cast<long long>(height) * width;
    const int col = static_cast<int>(p % width), row = static_cast<int>(p / width);
    float mom[5];
    ColumnSums<5>(moments, height, width, f.taps, row, col, mom);
    const float scale = f.inv_z_row[row] * f.inv_z_col[col];
    for (int j = 0; j < 5; ++j) mom[j] *= scale;
    const SsimPixelTerms t = SsimPixel(mom[0], mom[1], mom[2], mom[3], mom[4]);
    const double m = PixelWeight(mask, p);
    values[p] = m * t.ssim;
    if (grads == nullptr) return;
    const double dloss = dloss_scale * m;
    float g[3] = {0.0f, 0.0f, 0.0f};
    if (dloss != 0.0) {
      const SsimPixelGrad ds = SsimPixelGradient(t, mom[0], mom[1]);
      g[0] = static_cast<float>(dloss * ds.mx);
      g[1] = static_cast<float>(dloss * ds.exx);
      g[2] = static_cast<float>(dloss * ds.exy);
    }
    for (int j = 0; j < 3; ++j) grads[j * plane + p] = g[j] * scale;
  }
};

// G^T's column pass (unscaled) of the three row-passed gradients and the chain to x: grad += a + 2 x b + y c.
struct SsimBackwardColumn {
  const float* rows;
  const float* x;
  const float* y;
  int height, width;
  FilterView f;
  float* grad;
  SATSPLAT_HD void operator()(long long p) const {
    const int col = static_cast<int>(p % width), row = static_cast<int>(p / width);
    float acc[3];
    ColumnSums<3>(rows, height, width, f.taps, row, col, acc);
    grad[p] += acc[0] + 2 * x[p] * acc[1] + y[p] * acc[2];
  }
};

// ---- Pearson and the opacity entropy ----

struct WeightedValues {
  const float* r;
  const float* m;
  const float* mask;
  long long plane;
  double* out;  // 2 planes: w r, w m
  SATSPLAT_HD void operator()(long long p) const {
    const double w = PixelWeight(mask, p);
    out[p] = w * static_cast<double>(r[p]);
    out[plane + p] = w * static_cast<double>(m[p]);
  }
};

struct PearsonMoments {
  const float* r;
  const float* m;
  const float* mask;
  long long plane;
  double mean_r, mean_m;
  double* out;  // 3 planes: w a b, w a a, w b b
  SATSPLAT_HD void operator()(long long p) const {
    const double w = PixelWeight(mask, p);
    const double a = static_cast<double>(r[p]) - mean_r, b = static_cast<double>(m[p]) - mean_m;
    out[p] = w * a * b;
    out[plane + p] = w * a * a;
    out[2 * plane + p] = w * b * b;
  }
};

struct PearsonGrad {
  const float* r;
  const float* m;
  const float* mask;
  double mean_r, mean_m, denom, corr, s_rr;
  float* grad;
  SATSPLAT_HD void operator()(long long p) const {
    const double w = PixelWeight(mask, p);
    grad[p] = w > 0.0
                  ? static_cast<float>(PearsonPixelGradient(w, static_cast<double>(r[p]) - mean_r,
                                                            static_cast<double>(m[p]) - mean_m, denom, corr, s_rr))
                  : 0.0f;
  }
};

struct OpacityEntropy {
  const float* logits;
  double norm;
  double* values;
  float* grad;
  SATSPLAT_HD void operator()(long long i) const {
    const LogitEntropy h = OpacityEntropyOfLogit(static_cast<double>(logits[i]));
    values[i] = h.value;
    if (grad != nullptr) grad[i] = static_cast<float>(h.derivative * norm);
  }
};

// ---- normal consistency ----

// One pixel's term (values[p]), its gradients for the blended normal and alpha, and those of its two altitude
// differences (gdiff: 2 planes, columns then rows), the CPU's NormalConsistencyLoss loop.
struct NormalTerm {
  const float* blend;  // 3 planes
  const float* alpha;
  const float* altitude;
  const float* mask;
  int height, width;
  NormalCoeffs g;
  double norm;
  double* values;
  double* gdiff;
  float* grad_normal;
  float* grad_alpha;
  SATSPLAT_HD void operator()(long long p) const {
    const long long plane = static_cast<long long>(height) * width;
    const int col = static_cast<int>(p % width), row = static_cast<int>(p / width);
    const double m = PixelWeight(mask, p);
    values[p] = 0.0;
    gdiff[p] = 0.0;
    gdiff[plane + p] = 0.0;
    if (m <= 0.0) return;
    const double b[3] = {static_cast<double>(blend[p]), static_cast<double>(blend[plane + p]),
                         static_cast<double>(blend[2 * plane + p])};
    const NormalPixel r = NormalConsistencyAt(g, LineDifference(altitude + p, col, width, 1),
                                              LineDifference(altitude + p, row, height, width), b,
                                              static_cast<double>(alpha[p]), m, norm);
    values[p] = r.value;
    gdiff[p] = r.g_col;
    gdiff[plane + p] = r.g_row;
    if (grad_alpha != nullptr) grad_alpha[p] = static_cast<float>(m * norm);
    if (grad_normal != nullptr) {
      for (int k = 0; k < 3; ++k) grad_normal[k * plane + p] = static_cast<float>(-m * norm * r.normal[k]);
    }
  }
};

// dLoss/dA: the transposed differences gathered per pixel.
struct NormalAltitudeGather {
  const double* gdiff;
  int height, width;
  float* grad_altitude;
  SATSPLAT_HD void operator()(long long p) const {
    const long long plane = static_cast<long long>(height) * width;
    const int col = static_cast<int>(p % width), row = static_cast<int>(p / width);
    grad_altitude[p] = static_cast<float>(LineDifferenceTranspose(gdiff + p, col, width, 1) +
                                          LineDifferenceTranspose(gdiff + plane + p, row, height, width));
  }
};

// Logits per row of the opacity entropy's sum: the CPU's block (losses.cc, kEntropyBlock).
inline constexpr long long kLogitsPerRow = 4096;

// ---- the losses' sequences ----

// sum_p max(mask_p, 0) (the pixel count without a mask).
template <class E>
double WeightTotal(E& e, const float* mask, int height, int width) {
  const long long plane = static_cast<long long>(height) * width;
  if (mask == nullptr) return static_cast<double>(plane);
  double* v = e.Values(static_cast<std::size_t>(plane));
  e.Launch(plane, MaskWeights{mask, v});
  return e.Sum(v, plane, width);
}

template <typename Term, class E>
double PerElementMean(E& e, const float* input, const float* target, const float* mask, int channels, int height,
                      int width, double total, double scale, float* grad) {
  const long long plane = static_cast<long long>(height) * width, n = plane * channels;
  const double norm = 1.0 / (total * channels);
  double* v = e.Values(static_cast<std::size_t>(n));
  e.Launch(n, PerElement<Term>{input, target, mask, plane, scale * norm, v, grad});
  return e.Sum(v, n, width) * norm;
}

// The SSIM window's float taps and 1/Z (the CPU's GaussianFilter) in the executor's filter buffer.
template <class E>
FilterView MakeFilter(E& e, int height, int width) {
  std::vector<float> host;
  const double sum = SsimTapSum();
  for (int k = -kSsimRadius; k <= kSsimRadius; ++k) host.push_back(static_cast<float>(SsimTapWeight(k) / sum));
  for (int i = 0; i < height; ++i) host.push_back(static_cast<float>(SsimInsideInverse(i, height)));
  for (int i = 0; i < width; ++i) host.push_back(static_cast<float>(SsimInsideInverse(i, width)));
  float* d = e.Filter(host.size());
  e.Upload(d, host.data(), host.size());
  return {d, d + kSsimWindow, d + kSsimWindow + height};
}

// 1 - mean SSIM over channels and weighted pixels (total > 0); grad += scale d(1 - SSIM)/dpred when not null.
template <class E>
double SsimLossAccumulate(E& e, const float* pred, const float* target, const float* mask, int channels,
                          int height, int width, double total, double scale, float* grad) {
  const long long plane = static_cast<long long>(height) * width;
  const double norm = 1.0 / (total * channels);
  const FilterView f = MakeFilter(e, height, width);
  float* planes = e.Planes(static_cast<std::size_t>(5 * plane));
  float* grads = grad != nullptr ? e.Grads(static_cast<std::size_t>(3 * plane)) : nullptr;
  double* v = e.Values(static_cast<std::size_t>(plane));
  double sum = 0.0;
  for (int c = 0; c < channels; ++c) {
    const float* x = pred + c * plane;
    const float* y = target + c * plane;
    e.Launch(plane, RowPass<5, true>{x, y, height, width, f, planes});
    e.Launch(plane, SsimColumn{planes, height, width, f, mask, -scale * norm, v, grads});
    sum += e.Sum(v, plane, width);
    if (grad == nullptr) continue;
    e.Launch(plane, RowPass<3, false>{grads, nullptr, height, width, f, planes});
    e.Launch(plane, SsimBackwardColumn{planes, x, y, height, width, f, grad + c * plane});
  }
  return 1.0 - sum * norm;
}

// ImageLoss: (1 - lambda_ssim) L1 + lambda_ssim (1 - SSIM).
template <class E>
double ImageLossOn(E& e, const float* pred, const float* target, const float* mask, int channels, int height,
                   int width, double lambda_ssim, float* grad) {
  if (grad != nullptr) e.Zero(grad, static_cast<std::size_t>(height) * width * channels);
  const double total = WeightTotal(e, mask, height, width);
  if (!(total > 0.0)) return 0.0;
  const double l1 =
      PerElementMean<L1Term>(e, pred, target, mask, channels, height, width, total, 1.0 - lambda_ssim, grad);
  // lambda_ssim = 0 skips the SSIM filters altogether.
  const double ssim = lambda_ssim > 0.0 ? SsimLossAccumulate(e, pred, target, mask, channels, height, width, total,
                                                             lambda_ssim, grad)
                                        : 0.0;
  return (1.0 - lambda_ssim) * l1 + lambda_ssim * ssim;
}

// What PerPixelMeanOn averages: the shadow entropy H(V) (ShadowEntropyLoss) or the value itself (DistortionLoss).
enum class PerPixelLoss { kShadowEntropy, kDistortion };

template <class E>
double PerPixelMeanOn(E& e, PerPixelLoss kind, const float* input, const float* mask, int channels, int height,
                      int width, float* grad) {
  if (grad != nullptr) e.Zero(grad, static_cast<std::size_t>(height) * width * channels);
  const double total = WeightTotal(e, mask, height, width);
  if (!(total > 0.0)) return 0.0;
  return kind == PerPixelLoss::kShadowEntropy
             ? PerElementMean<EntropyTerm>(e, input, nullptr, mask, channels, height, width, total, 1.0, grad)
             : PerElementMean<IdentityTerm>(e, input, nullptr, mask, channels, height, width, total, 1.0, grad);
}

// OpacityEntropyLoss over n logits (the caller checks that they are finite).
template <class E>
double OpacityEntropyOn(E& e, const float* logits, std::size_t n, float* grad) {
  if (n == 0) return 0.0;
  const double norm = 1.0 / static_cast<double>(n);
  double* v = e.Values(n);
  e.Launch(static_cast<long long>(n), OpacityEntropy{logits, norm, v, grad});
  return e.Sum(v, static_cast<long long>(n), kLogitsPerRow) * norm;
}

// PearsonDepthLoss of two single-plane maps (two passes: the means, then the centred sums).
template <class E>
double PearsonDepthOn(E& e, const float* rendered, const float* mono, const float* mask, int height, int width,
                      float* grad) {
  const long long plane = static_cast<long long>(height) * width;
  if (grad != nullptr) e.Zero(grad, static_cast<std::size_t>(plane));
  const double total = WeightTotal(e, mask, height, width);
  if (!(total > 0.0)) return 1.0;
  double* v = e.Values(static_cast<std::size_t>(3 * plane));
  e.Launch(plane, WeightedValues{rendered, mono, mask, plane, v});
  const double mean_r = e.Sum(v, plane, width) / total, mean_m = e.Sum(v + plane, plane, width) / total;
  e.Launch(plane, PearsonMoments{rendered, mono, mask, plane, mean_r, mean_m, v});
  const double s_rm = e.Sum(v, plane, width), s_rr = e.Sum(v + plane, plane, width),
               s_mm = e.Sum(v + 2 * plane, plane, width);
  if (s_rr / total <= kPearsonVarianceFloor || s_mm / total <= kPearsonVarianceFloor) return 1.0;
  const double denom = splat::MathSqrt(s_rr * s_mm);
  const double corr = s_rm / denom;
  if (grad != nullptr) e.Launch(plane, PearsonGrad{rendered, mono, mask, mean_r, mean_m, denom, corr, s_rr, grad});
  return 1.0 - corr;
}

// NormalConsistencyLoss for the camera's coefficients g (losses.h, NormalGeometryOf); any gradient may be null.
template <class E>
double NormalConsistencyOn(E& e, const float* blend, const float* alpha, const float* altitude, const float* mask,
                           int height, int width, const NormalCoeffs& g, float* grad_normal, float* grad_alpha,
                           float* grad_altitude) {
  const long long plane = static_cast<long long>(height) * width;
  if (grad_normal != nullptr) e.Zero(grad_normal, static_cast<std::size_t>(3 * plane));
  if (grad_alpha != nullptr) e.Zero(grad_alpha, static_cast<std::size_t>(plane));
  if (grad_altitude != nullptr) e.Zero(grad_altitude, static_cast<std::size_t>(plane));
  const double total = WeightTotal(e, mask, height, width);
  if (!(total > 0.0)) return 0.0;
  const double norm = 1.0 / total;
  double* v = e.Values(static_cast<std::size_t>(3 * plane));
  e.Launch(plane, NormalTerm{blend, alpha, altitude, mask, height, width, g, norm, v, v + plane, grad_normal,
                             grad_alpha});
  const double sum = e.Sum(v, plane, width);
  if (grad_altitude != nullptr) e.Launch(plane, NormalAltitudeGather{v + plane, height, width, grad_altitude});
  return sum * norm;
}

}  // namespace satsplat::optim::kernels
