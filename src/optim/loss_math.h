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

}  // namespace satsplat::optim
