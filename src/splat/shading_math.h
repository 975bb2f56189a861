#pragma once
// The per-pixel math of the satellite image formation (image_formation.h, steps 3-5), forward and backward:
// the sun-camera pixel q(x) of the surface a pixel sees, the edge-clamped bilinear lookup D_sun of the sun
// render's altitude S at q, the visibility V = exp(-rho max(0, D_sun - A - eps)) and the shaded colour
// R = (C albedo + c) (V + (1 - V) L_a).
//
// Like pair_math.h for the rasterizer, this header is the single definition of that function: the CPU image
// formation (image_formation.cc, float and double) and the CUDA kernels (image_formation_cuda.cu) call these
// functions, so both compute the same thing. Plain arrays and scalar maths only, every function SATSPLAT_HD.

#include "splat/pair_math.h"

namespace satsplat::splat {

SATSPLAT_HD inline float MathFloor(float x) { return floorf(x); }
SATSPLAT_HD inline double MathFloor(double x) { return floor(x); }

// q = K (x - b_main) + k A + b_sun: the sun pixel of the point p with W p + b_main = x and p.z = A (K, k from
// [W; e_z]^-1 and the sun camera, image_formation.cc). Row-major K. Double precision on every backend.
struct SunMapCoeffs {
  double K[4] = {0, 0, 0, 0};
  double k[2] = {0, 0};
  double b_main[2] = {0, 0};
  double b_sun[2] = {0, 0};
};

// The shading's constants for one view: shadow density rho and bias eps, the radiometric gain C (row-major),
// bias c and ambient light L_a.
template <typename T>
struct ShadeConstants {
  T rho = 0, eps = 0;
  T gain[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  T bias[3] = {0, 0, 0};
  T ambient[3] = {0, 0, 0};
};

// One view's shading inputs as planes in one memory space (host or device; row-major, channel-major): the albedo
// (3 planes of width x height: the main render's first feature planes), the altitude A (one plane) and the sun
// render's altitude S (one plane of sun_width x sun_height).
struct ShadePlanes {
  int width = 0, height = 0, sun_width = 0, sun_height = 0;
  const float* albedo = nullptr;
  const float* altitude = nullptr;
  const float* sun_altitude = nullptr;
};

// The view's sums of the shading's backward as one array (the device's and the executor's order): gain (9,
// row-major), bias (3), ambient (3), q (2).
inline constexpr int kShadeSums = 17;

// q(x) for the pixel centre (col, row) seeing altitude `a`.
SATSPLAT_HD_INLINE void SunPixelOf(const SunMapCoeffs& m, int col, int row, double a, double q[2]) {
  const double dx = double(col) - m.b_main[0], dy = double(row) - m.b_main[1];
  q[0] = (m.K[0] * dx + m.K[1] * dy) + m.k[0] * a + m.b_sun[0];
  q[1] = (m.K[2] * dx + m.K[3] * dy) + m.k[1] * a + m.b_sun[1];
}

// v clamped to [0, hi].
SATSPLAT_HD_INLINE int ClampIndex(int v, int hi) { return v < 0 ? 0 : (v > hi ? hi : v); }

// The four edge-clamped texels around q and q's fractional offsets.
template <typename T>
struct BilinearTap {
  int x0, x1, y0, y1;
  T fx, fy;
};

template <typename T>
SATSPLAT_HD_INLINE BilinearTap<T> BilinearTapAt(T qx, T qy, int width, int height) {
  const T fx0 = MathFloor(qx), fy0 = MathFloor(qy);
  BilinearTap<T> s;
  s.fx = qx - fx0;
  s.fy = qy - fy0;
  // Clamp in floating point before converting so that far-away samples do not overflow int.
  const T cx = MathMin(MathMax(fx0, T(-1)), static_cast<T>(width));
  const T cy = MathMin(MathMax(fy0, T(-1)), static_cast<T>(height));
  const int ix = static_cast<int>(cx), iy = static_cast<int>(cy);
  s.x0 = ClampIndex(ix, width - 1);
  s.x1 = ClampIndex(ix + 1, width - 1);
  s.y0 = ClampIndex(iy, height - 1);
  s.y1 = ClampIndex(iy + 1, height - 1);
  return s;
}

// The bilinear sample of the row-major `width` x `height` image S at the tap.
template <typename T>
SATSPLAT_HD_INLINE T BilinearSample(const BilinearTap<T>& t, const T* S, int width) {
  const T s00 = S[t.y0 * width + t.x0], s01 = S[t.y0 * width + t.x1];
  const T s10 = S[t.y1 * width + t.x0], s11 = S[t.y1 * width + t.x1];
  return (T(1) - t.fy) * ((T(1) - t.fx) * s00 + t.fx * s01) + t.fy * ((T(1) - t.fx) * s10 + t.fx * s11);
}

// The four texel indices of a tap and their bilinear weights, in the order the CPU scatter adds them (y0x0,
// y0x1, y1x0, y1x1).
template <typename T>
SATSPLAT_HD_INLINE void BilinearWeights(const BilinearTap<T>& t, int width, int index[4], T weight[4]) {
  index[0] = t.y0 * width + t.x0;
  index[1] = t.y0 * width + t.x1;
  index[2] = t.y1 * width + t.x0;
  index[3] = t.y1 * width + t.x1;
  weight[0] = (T(1) - t.fy) * (T(1) - t.fx);
  weight[1] = (T(1) - t.fy) * t.fx;
  weight[2] = t.fy * (T(1) - t.fx);
  weight[3] = t.fy * t.fx;
}

// One pixel's forward: q, D_sun, V and R.
template <typename T>
struct ShadedPixel {
  T qx = 0, qy = 0, d = 0, vis = 1;
  T rendered[3] = {0, 0, 0};
};

// C albedo + c for channel `c`.
template <typename T>
SATSPLAT_HD_INLINE T CorrectedChannel(const ShadeConstants<T>& k, const T albedo[3], int c) {
  return k.gain[3 * c] * albedo[0] + k.gain[3 * c + 1] * albedo[1] + k.gain[3 * c + 2] * albedo[2] + k.bias[c];
}

// The pixel (col, row) seeing altitude `a` with albedo `albedo`, against the sun render S (sw x sh, row-major).
template <typename T>
SATSPLAT_HD_INLINE ShadedPixel<T> ShadePixel(const SunMapCoeffs& m, const ShadeConstants<T>& k, int col, int row,
                                             T a, const T albedo[3], const T* S, int sw, int sh) {
  ShadedPixel<T> p;
  double q[2];
  SunPixelOf(m, col, row, static_cast<double>(a), q);
  p.qx = static_cast<T>(q[0]);
  p.qy = static_cast<T>(q[1]);
  p.d = BilinearSample(BilinearTapAt(p.qx, p.qy, sw, sh), S, sw);
  p.vis = MathExp(-k.rho * MathMax(T(0), p.d - a - k.eps));
  for (int c = 0; c < 3; ++c)
    p.rendered[c] = CorrectedChannel(k, albedo, c) * (p.vis + (T(1) - p.vis) * k.ambient[c]);
  return p;
}

// One pixel's backward for dL/dR (`grad_rendered`) and dL/dV (`grad_vis`): the gradients on the albedo and on A,
// dL/dD_sun (g_d, 0 where the pixel is lit, to be scattered into S by BilinearWeights at q), and the pixel's
// terms of the view's sums (gain, bias, ambient, q; in double, added by the caller).
template <typename T>
struct ShadedPixelGrad {
  T albedo[3] = {0, 0, 0};
  T a = 0;
  T d = 0;
  double q[2] = {0, 0};
  double gain[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
  double bias[3] = {0, 0, 0};
  double ambient[3] = {0, 0, 0};
};

// `a`, `vis`, `d`, (qx, qy) as ShadePixel gave them; `receiver_gradient` false drops the gradient on A
// (ImageFormationOptions::receiver_gradient).
template <typename T>
SATSPLAT_HD_INLINE ShadedPixelGrad<T> ShadePixelBackward(const SunMapCoeffs& m, const ShadeConstants<T>& k, T a,
                                                         T vis, T d, T qx, T qy, const T albedo[3],
                                                         const T grad_rendered[3], T grad_vis, const T* S, int sw,
                                                         int sh, bool receiver_gradient) {
  ShadedPixelGrad<T> g;
  T g_corr[3];
  T g_vis = grad_vis;
  for (int c = 0; c < 3; ++c) {
    const T corrected = CorrectedChannel(k, albedo, c);
    const T gr = grad_rendered[c];
    const T shade = vis + (T(1) - vis) * k.ambient[c];
    g_corr[c] = gr * shade;
    const T g_shade = gr * corrected;
    g.ambient[c] = static_cast<double>(g_shade * (T(1) - vis));
    g_vis += g_shade * (T(1) - k.ambient[c]);
  }
  for (int c = 0; c < 3; ++c) {
    g.bias[c] = static_cast<double>(g_corr[c]);
    for (int j = 0; j < 3; ++j) g.gain[3 * c + j] = static_cast<double>(g_corr[c] * albedo[j]);
  }
  // albedo gradient: C^T g_corr
  for (int j = 0; j < 3; ++j)
    g.albedo[j] = k.gain[j] * g_corr[0] + k.gain[3 + j] * g_corr[1] + k.gain[6 + j] * g_corr[2];
  T g_a = T(0);
  if (d - a - k.eps > T(0)) {
    // V = exp(-rho (D - A - eps))
    const T g_excess = -k.rho * vis * g_vis;
    g_a -= g_excess;
    g.d = g_excess;
    const BilinearTap<T> t = BilinearTapAt(qx, qy, sw, sh);
    const T s00 = S[t.y0 * sw + t.x0], s01 = S[t.y0 * sw + t.x1];
    const T s10 = S[t.y1 * sw + t.x0], s11 = S[t.y1 * sw + t.x1];
    const T dd_dqx = (T(1) - t.fy) * (s01 - s00) + t.fy * (s11 - s10);
    const T dd_dqy = (T(1) - t.fx) * (s10 - s00) + t.fx * (s11 - s01);
    g.q[0] = static_cast<double>(g.d * dd_dqx);
    g.q[1] = static_cast<double>(g.d * dd_dqy);
    // q = K (x - b) + k A + b_sun
    g_a += static_cast<T>(m.k[0] * g.q[0] + m.k[1] * g.q[1]);
  }
  g.a = receiver_gradient ? g_a : T(0);
  return g;
}

}  // namespace satsplat::splat
