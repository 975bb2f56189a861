#pragma once
// The per-pixel and per-element maths of the losses (losses.h): the single definition that the CPU losses
// (losses.cc) and the device's (losses_cuda.cu) run, as pair_math.h is for the rasterizer and adam_math.h for the
// Adam step. Scalar maths in double only, SATSPLAT_HD; the filters, masks and sums around them live with each
// backend.

#include "splat/pair_math.h"

namespace satsplat::optim {

// SSIM window: Gaussian, 11 x 11, sigma 1.5 (Wang et al. 2004; 3DGS), constants C1 = (K1 L)^2, C2 = (K2 L)^2
// with K1 = 0.01, K2 = 0.03 (Wang et al. 2004) and dynamic range L = 1 (images in [0, 1]).
inline constexpr int kSsimWindow = 11;
inline constexpr int kSsimRadius = kSsimWindow / 2;
inline constexpr double kSsimSigma = 1.5;
inline constexpr double kSsimC1 = 0.01 * 0.01;
inline constexpr double kSsimC2 = 0.03 * 0.03;
// Clamp of the shadow visibility for the entropy's logarithms: V in [eps, 1 - eps]. Ours (the paper gives no
// value): 1e-6 keeps log(1 - eps) representable in float and H(eps) ~ 1.5e-5, i.e. a fully
// lit or fully shadowed pixel costs almost nothing; outside the clamp the gradient is 0.
inline constexpr double kEntropyEps = 1e-6;
// Pearson depth loss: a map whose weighted variance (in its units squared) is at most this is constant, and the
// loss is then 1 with a zero gradient (the correlation is undefined). Ours: far below any real relief (1e-6 m
// standard deviation) and far above double rounding of a constant map.
inline constexpr double kPearsonVarianceFloor = 1e-12;

// The unnormalised Gaussian tap k of the SSIM window (k in [-kSsimRadius, kSsimRadius]); the filters divide the
// taps by their sum.
SATSPLAT_HD_INLINE double SsimTapWeight(int k) { return exp(-0.5 * k * k / (kSsimSigma * kSsimSigma)); }
// Their sum, added from -kSsimRadius up.
SATSPLAT_HD_INLINE double SsimTapSum() {
  double sum = 0;
  for (int k = -kSsimRadius; k <= kSsimRadius; ++k) sum += SsimTapWeight(k);
  return sum;
}
// Borders: the window is truncated to the image and renormalised (losses.cc, "SSIM"). 1 / Z at index i of a line
// of n pixels, Z the part of the window's weight inside the line: SsimTapSum() over the sum of the taps inside.
SATSPLAT_HD_INLINE double SsimInsideInverse(int i, int n) {
  double inside = 0;
  const int lo = -i > -kSsimRadius ? -i : -kSsimRadius, hi = n - 1 - i < kSsimRadius ? n - 1 - i : kSsimRadius;
  for (int k = lo; k <= hi; ++k) inside += SsimTapWeight(k);
  return SsimTapSum() / inside;
}

// One pixel's SSIM from the filtered moments mx = G x, my = G y, exx = G x^2, eyy = G y^2, exy = G xy:
// SSIM = a1 a2 / (b1 b2), a1 = 2 mx my + C1, b1 = mx^2 + my^2 + C1, a2 = 2 sxy + C2, b2 = sxx + syy + C2 with
// sxx = exx - mx^2, syy = eyy - my^2, sxy = exy - mx my.
struct SsimPixelTerms {
  double a1, b1, a2, b2, ssim;
};
SATSPLAT_HD_INLINE SsimPixelTerms SsimPixel(double mx, double my, double exx, double eyy, double exy) {
  SsimPixelTerms t;
  t.a1 = 2 * mx * my + kSsimC1;
  t.b1 = mx * mx + my * my + kSsimC1;
  t.a2 = 2 * (exy - mx * my) + kSsimC2;
  t.b2 = (exx - mx * mx) + (eyy - my * my) + kSsimC2;
  t.ssim = t.a1 * t.a2 / (t.b1 * t.b2);
  return t;
}

// dSSIM/d(mx), d(exx), d(exy) of SsimPixel at one pixel (y is the constant target: its moments get none).
struct SsimPixelGrad {
  double mx, exx, exy;
};
SATSPLAT_HD_INLINE SsimPixelGrad SsimPixelGradient(const SsimPixelTerms& t, double mx, double my) {
  const double ds_dsxy = t.ssim * 2 / t.a2, ds_dsxx = -t.ssim / t.b2;
  SsimPixelGrad g;
  // mx enters a1 and b1 directly, and sxy = exy - mx my, sxx = exx - mx^2.
  g.mx = t.ssim * (2 * my / t.a1 - 2 * mx / t.b1) - ds_dsxy * my - ds_dsxx * 2 * mx;
  g.exx = ds_dsxx;
  g.exy = ds_dsxy;
  return g;
}

// d|d|/dd, 0 at an exact tie.
SATSPLAT_HD_INLINE double AbsDerivative(double d) { return d > 0 ? 1.0 : d < 0 ? -1.0 : 0.0; }

// H(V) = -(V log V + (1 - V) log(1 - V)) with V clamped to [kEntropyEps, 1 - kEntropyEps], and its derivative
// (0 outside the clamp, where H is flat).
SATSPLAT_HD_INLINE double ClampedEntropy(double v) {
  v = v < kEntropyEps ? kEntropyEps : v > 1.0 - kEntropyEps ? 1.0 - kEntropyEps : v;
  return -(v * log(v) + (1.0 - v) * log(1.0 - v));
}
SATSPLAT_HD_INLINE double ClampedEntropyDerivative(double v) {
  if (v < kEntropyEps || v > 1.0 - kEntropyEps) return 0.0;
  return log((1.0 - v) / v);
}

// The opacity entropy of one logit l, H(sigmoid(l)), in a stable form, and dH/dl. With o = sigmoid(l):
// -log o = softplus(-l), -log(1 - o) = softplus(l), so H = o softplus(-l) + (1 - o) softplus(l), and dH/dl =
// log((1 - o) / o) o (1 - o) = -l o (1 - o). With e = exp(-|l|) and L = log1p(e): softplus(+-l) = max(+-l, 0) + L
// and o = 1 / (1 + e) or e / (1 + e), one exp and one log1p a logit.
struct LogitEntropy {
  double value, derivative;
};
SATSPLAT_HD_INLINE LogitEntropy OpacityEntropyOfLogit(double l) {
  const double e = exp(-fabs(l));
  const double log1p_e = log1p(e);
  const double o = l >= 0 ? 1.0 / (1.0 + e) : e / (1.0 + e);
  LogitEntropy r;
  r.value = o * ((-l > 0 ? -l : 0.0) + log1p_e) + (1.0 - o) * ((l > 0 ? l : 0.0) + log1p_e);
  r.derivative = -l * o * (1.0 - o);
  return r;
}

// The gradient of 1 - corr(r, m) at one pixel of weight w with centred values a = r - mean_r, b = m - mean_m:
// d corr / d r_p = w (b / sqrt(s_rr s_mm) - corr a / s_rr); the means' derivatives cancel (sum w b = sum w a =
// 0). `denom` = sqrt(s_rr s_mm).
SATSPLAT_HD_INLINE double PearsonPixelGradient(double w, double a, double b, double denom, double corr,
                                               double s_rr) {
  return -w * (b / denom - corr * a / s_rr);
}

// ---- normal consistency (losses.h, NormalConsistencyLoss; losses.cc, "Normal consistency") ----

// The difference of a line of n values at i (stride between neighbours): central inside, one-sided at the ends; 0
// for a line of one value.
template <typename T>
SATSPLAT_HD_INLINE double LineDifference(const T* v, int i, int n, long long stride) {
  if (n < 2) return 0.0;
  if (i == 0) return static_cast<double>(v[stride]) - static_cast<double>(v[0]);
  if (i == n - 1) return static_cast<double>(v[0]) - static_cast<double>(v[-stride]);
  return 0.5 * (static_cast<double>(v[stride]) - static_cast<double>(v[-stride]));
}

// The transpose of LineDifference at i: sum over the line's differences j of g_j d(difference_j)/d(v_i), for the
// per-pixel gradients g of the differences (g points at pixel i's; the same stride). A gather, so that each output
// is one thread's.
SATSPLAT_HD_INLINE double LineDifferenceTranspose(const double* g, int i, int n, long long stride) {
  if (n < 2) return 0.0;
  double sum = 0.0;
  if (i == 0) sum -= g[0];
  if (i == n - 1) sum += g[0];
  if (i - 1 >= 0) sum += i - 1 == 0 ? g[-stride] : 0.5 * g[-stride];        // j = i - 1 (never the last)
  if (i + 1 <= n - 1) sum -= i + 1 == n - 1 ? g[stride] : 0.5 * g[stride];  // j = i + 1 (never the first)
  return sum;
}

// The camera's part of the surface normal: t = t0 + a t_col + c t_row for the altitude differences a (along
// columns) and c (along rows), N = sign t / |t| faces the camera (losses.cc, NormalGeometryOf).
struct NormalCoeffs {
  double t0[3], t_col[3], t_row[3];
  double sign;
};

// One pixel of weight m > 0 of the normal consistency: its term m (alpha - n_blend . N), N, and the gradients of
// norm times the term with respect to the two altitude differences (dLoss/dN = -m norm n_blend; dN/dt = sign
// (I - t_hat t_hat^T) / |t|).
struct NormalPixel {
  double value;
  double normal[3];
  double g_col, g_row;
};
// t / |t| for the differences a, c into t_hat; returns |t| (never 0: see losses.cc). The normal is sign t_hat.
SATSPLAT_HD_INLINE double SurfaceDirection(const NormalCoeffs& g, double a, double c, double t_hat[3]) {
  double t[3];
  for (int k = 0; k < 3; ++k) t[k] = g.t0[k] + a * g.t_col[k] + c * g.t_row[k];
  const double t_norm = splat::MathSqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
  for (int k = 0; k < 3; ++k) t_hat[k] = t[k] / t_norm;
  return t_norm;
}

SATSPLAT_HD_INLINE NormalPixel NormalConsistencyAt(const NormalCoeffs& g, double a, double c,
                                                   const double blend[3], double alpha, double m, double norm) {
  double t_hat[3];
  const double t_norm = SurfaceDirection(g, a, c, t_hat);
  NormalPixel r;
  for (int k = 0; k < 3; ++k) r.normal[k] = g.sign * t_hat[k];
  r.value = m * (alpha - (blend[0] * r.normal[0] + blend[1] * r.normal[1] + blend[2] * r.normal[2]));
  double g_n[3];
  for (int k = 0; k < 3; ++k) g_n[k] = -m * norm * blend[k];
  const double along = t_hat[0] * g_n[0] + t_hat[1] * g_n[1] + t_hat[2] * g_n[2];
  r.g_col = 0.0;
  r.g_row = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double g_t = g.sign * (g_n[k] - t_hat[k] * along) / t_norm;
    r.g_col += g_t * g.t_col[k];
    r.g_row += g_t * g.t_row[k];
  }
  return r;
}

}  // namespace satsplat::optim
