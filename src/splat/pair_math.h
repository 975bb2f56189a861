#pragma once
// The per-surfel and per-(surfel, pixel) math of the 2DGS rasterizer under an affine camera, forward and backward.
//
// This header is the single definition of the rendered function: the tiled CPU rasterizer (float and double),
// the dense double-precision reference and the CUDA translation unit all call these functions, so they compute
// the same thing. It therefore uses only plain arrays and scalar maths (no Eigen, no std containers) and marks
// every function SATSPLAT_HD (`__host__ __device__` under nvcc).
//
// Model (docs/architecture.md, "The forward model (src/splat)"; paper section "2D Gaussian Splatting"):
//   surfel i: centre p, unit quaternion q -> rotation R = [t_u t_v n], scales s_u, s_v, opacity o;
//   P(u, v) = p + s_u u t_u + s_v v t_v; the pixel of P is x = x0 + A (u, v) with x0 = W p + b and
//   A = [s_u W t_u, s_v W t_v], so the ray-surfel intersection is (u, v) = A^-1 (x - x0) (affine camera: the
//   ray through a pixel is parallel to the view direction, A is the same for every pixel).
//   G = exp(-(u^2 + v^2) / 2); object-space low-pass of 2DGS: G_hat = max(G, exp(-|x - x0|^2 / (2 sigma_lp^2)));
//   alpha = min(kAlphaMax, o G_hat), skipped when below kAlphaMin.

#if defined(__CUDACC__)
#define SATSPLAT_HD __host__ __device__
#define SATSPLAT_HD_INLINE __host__ __device__ __forceinline__
#else
#define SATSPLAT_HD
// Forced inlining for the per-pair functions called inside the vectorised pixel loops.
#define SATSPLAT_HD_INLINE inline __attribute__((always_inline))
#endif

#include <cmath>
#include <cstdint>
#include <cstring>

namespace satsplat::splat {

// ---- Named constants (each cites where its default comes from) -------------------------------------------------

// Early stop of front-to-back blending: a pixel stops once its transmittance would drop below this
// (3DGS/2DGS rasterizers; docs/architecture.md, "The forward model (src/splat)").
inline constexpr double kTransmittanceMin = 1e-4;
// Pairs whose alpha is below this are skipped (3DGS/2DGS; docs/architecture.md, "The forward model (src/splat)").
inline constexpr double kAlphaMin = 1.0 / 255.0;
// Alpha is clamped to this so that 1 - alpha never vanishes and the backward can divide by it (3DGS/2DGS).
inline constexpr double kAlphaMax = 0.99;
// Standard deviation of 2DGS's object-space low-pass filter in pixels. 2DGS uses FilterSize = sqrt(2)/2 and
// rho_2d = |x - x0|^2 / FilterSize^2, compared with rho_3d = u^2 + v^2 inside exp(-rho / 2); that is a screen
// Gaussian exp(-|x - x0|^2 / (2 sigma^2)) with sigma = sqrt(2)/2 px (variance 1/2 px^2).
inline constexpr double kLowPassSigmaPx = 0.70710678118654752440;
// A surfel whose Jacobian A has |det A| <= kDegenerateDetRatio * |A|_F^2 / 2 is seen exactly edge-on: its
// intersection is undefined, G is taken as 0 and only the low-pass filter renders it (finite everywhere).
inline constexpr double kDegenerateDetRatio = 1e-6;
// |n . d| below which the normal is not flipped towards the camera (exactly edge-on surfels; above float noise).
inline constexpr double kNormalFlipTolerance = 1e-5;
// Tile edge in pixels (3DGS/2DGS; docs/architecture.md, "The forward model (src/splat)").
inline constexpr int kTileSize = 16;

// ---- Scalar helpers that resolve to the right overload on host and device ------------------------------------

SATSPLAT_HD inline float MathExp(float x) { return expf(x); }
SATSPLAT_HD inline double MathExp(double x) { return exp(x); }
SATSPLAT_HD inline float MathSqrt(float x) { return sqrtf(x); }
SATSPLAT_HD inline double MathSqrt(double x) { return sqrt(x); }
SATSPLAT_HD inline float MathLog(float x) { return logf(x); }
SATSPLAT_HD inline double MathLog(double x) { return log(x); }
SATSPLAT_HD inline float MathAbs(float x) { return fabsf(x); }
SATSPLAT_HD inline double MathAbs(double x) { return fabs(x); }
// exp(x) for x in [-88, 0] in float without a libm call: 2^(x log2 e) split into an integer power (exponent
// bits) and 2^f, f in [-1/2, 1/2], by a degree-6 Taylor polynomial (relative error below 2e-7, about 3 float
// ulps). It is branch-free, so the per-pair loops vectorise and inline it; the double path uses exp itself.
SATSPLAT_HD_INLINE float FastExpNonPositive(float x) {
  x = x < -87.0f ? -87.0f : x;
  const float t = x * 1.44269504088896341f;
  // Round to nearest with the 1.5 * 2^23 trick (no floor call; exact for |t| < 2^22).
  const float r = (t + 12582912.0f) - 12582912.0f;
  const float f = t - r;
  float p = 1.5403530393381608e-4f;
  p = p * f + 1.3333558146428443e-3f;
  p = p * f + 9.6181291076284772e-3f;
  p = p * f + 5.5504108664821580e-2f;
  p = p * f + 2.4022650695910071e-1f;
  p = p * f + 6.9314718055994531e-1f;
  p = p * f + 1.0f;
  const int bits = (static_cast<int>(r) + 127) << 23;
#if defined(__CUDA_ARCH__)
  return p * __int_as_float(bits);
#else
  float scale;
  __builtin_memcpy(&scale, &bits, sizeof(scale));
  return p * scale;
#endif
}
// The Gaussian weight exp(-rho / 2) of a pair (rho >= 0).
SATSPLAT_HD_INLINE float PairWeight(float rho) { return FastExpNonPositive(-0.5f * rho); }
SATSPLAT_HD_INLINE double PairWeight(double rho) { return exp(-0.5 * rho); }

template <typename T>
SATSPLAT_HD inline T MathMax(T a, T b) {
  return a > b ? a : b;
}
template <typename T>
SATSPLAT_HD inline T MathMin(T a, T b) {
  return a < b ? a : b;
}

// ---- Camera as the per-surfel math sees it
// ----------------------------------------------------------------------

// pixel = W p + b; view_dir = normalised (w1 x w2) with view_dir.z < 0; the rendered "value" (depth channel) of a
// point P is value_axis . P: view_dir for depth along the view, (0, 0, 1) for tile-frame altitude.
template <typename T>
struct PairCamera {
  T W[6];  // row-major 2x3
  T b[2];
  T view_dir[3];
  T value_axis[3];
};

// ---- Per-surfel projection
// --------------------------------------------------------------------------------------

// What one surfel looks like to one camera: everything the per-pixel loop needs.
template <typename T>
struct ProjectedSurfel {
  T x0[2];           // pixel of the centre
  T minv[4];         // A^-1, row-major (zero when degenerate)
  T opacity;         // sigmoid(logit)
  T rho_cut;         // pixels with rho > rho_cut have alpha < kAlphaMin: 2 ln(255 o); negative = invisible
  T value0;          // rendered value at the centre: value_axis . p
  T value_uv[2];     // d value / d(u, v) = (s_u value_axis . t_u, s_v value_axis . t_v)
  T normal[3];       // world normal n = R e_z, flipped to face the camera (n . view_dir <= 0)
  T sort_depth;      // view_dir . p, the key of the front-to-back order
  T half_extent[2];  // half size in pixels (x, y) of the AABB outside of which alpha < kAlphaMin
  int degenerate;    // 1 when seen edge-on (see kDegenerateDetRatio)
};

// Rotation columns of the unit quaternion (w, x, y, z): t_u = R e_x, t_v = R e_y, n = R e_z.
template <typename T>
SATSPLAT_HD inline void QuatColumns(const T q[4], T tu[3], T tv[3], T n[3]) {
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  tu[0] = T(1) - T(2) * (y * y + z * z);
  tu[1] = T(2) * (x * y + w * z);
  tu[2] = T(2) * (x * z - w * y);
  tv[0] = T(2) * (x * y - w * z);
  tv[1] = T(1) - T(2) * (x * x + z * z);
  tv[2] = T(2) * (y * z + w * x);
  n[0] = T(2) * (x * z + w * y);
  n[1] = T(2) * (y * z - w * x);
  n[2] = T(1) - T(2) * (x * x + y * y);
}

// Backward of QuatColumns: accumulates dL/dq (of the unit quaternion) from dL/dt_u, dL/dt_v, dL/dn.
template <typename T>
SATSPLAT_HD inline void QuatColumnsBackward(const T q[4], const T gu[3], const T gv[3], const T gn[3], T gq[4]) {
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  const T two = T(2), four = T(4);
  // t_u
  gq[0] += gu[1] * two * z - gu[2] * two * y;
  gq[1] += gu[1] * two * y + gu[2] * two * z;
  gq[2] += -gu[0] * four * y + gu[1] * two * x - gu[2] * two * w;
  gq[3] += -gu[0] * four * z + gu[1] * two * w + gu[2] * two * x;
  // t_v
  gq[0] += -gv[0] * two * z + gv[2] * two * x;
  gq[1] += gv[0] * two * y - gv[1] * four * x + gv[2] * two * w;
  gq[2] += gv[0] * two * x + gv[2] * two * z;
  gq[3] += -gv[0] * two * w - gv[1] * four * z + gv[2] * two * y;
  // n
  gq[0] += gn[0] * two * y - gn[1] * two * x;
  gq[1] += gn[0] * two * z - gn[1] * two * w - gn[2] * four * x;
  gq[2] += gn[0] * two * w + gn[1] * two * z - gn[2] * four * y;
  gq[3] += gn[0] * two * x + gn[1] * two * y;
}

template <typename T>
SATSPLAT_HD inline T Dot3(const T a[3], const T b[3]) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

// Intermediate quantities of the projection that its backward needs again.
template <typename T>
struct SurfelFrame {
  T qn[4];  // normalised quaternion
  T qnorm;  // |q| as stored
  T tu[3], tv[3], n[3];
  T scale[2];        // exp(log_scale)
  T wtu[2], wtv[2];  // W t_u, W t_v
  T normal_sign;     // +1 or -1 (normal flipped to face the camera)
};

// The surfel's frame under the camera: normalised quaternion, rotation columns, scales, W t_u, W t_v and the
// normal's sign (the part of the projection its backward needs besides the projected surfel).
template <typename T>
SATSPLAT_HD inline void MakeSurfelFrame(const T quat[4], const T log_scale[2], const PairCamera<T>& cam,
                                        SurfelFrame<T>* frame) {
  SurfelFrame<T>& f = *frame;
  f.qnorm = MathSqrt(quat[0] * quat[0] + quat[1] * quat[1] + quat[2] * quat[2] + quat[3] * quat[3]);
  const T inv_norm = f.qnorm > T(0) ? T(1) / f.qnorm : T(0);
  for (int k = 0; k < 4; ++k) f.qn[k] = quat[k] * inv_norm;
  if (f.qnorm <= T(0)) f.qn[0] = T(1);
  QuatColumns(f.qn, f.tu, f.tv, f.n);
  f.scale[0] = MathExp(log_scale[0]);
  f.scale[1] = MathExp(log_scale[1]);
  const T* W = cam.W;
  f.wtu[0] = W[0] * f.tu[0] + W[1] * f.tu[1] + W[2] * f.tu[2];
  f.wtu[1] = W[3] * f.tu[0] + W[4] * f.tu[1] + W[5] * f.tu[2];
  f.wtv[0] = W[0] * f.tv[0] + W[1] * f.tv[1] + W[2] * f.tv[2];
  f.wtv[1] = W[3] * f.tv[0] + W[4] * f.tv[1] + W[5] * f.tv[2];
  // Flip to face the camera; a surfel within kNormalFlipTolerance of edge-on keeps its sign, so that float and
  // double agree on exactly edge-on surfels.
  f.normal_sign = Dot3(f.n, cam.view_dir) > T(kNormalFlipTolerance) ? T(-1) : T(1);
}

// Projects one surfel. Always fills `out`; an invisible surfel gets rho_cut < 0.
template <typename T>
SATSPLAT_HD inline void ProjectSurfel(const T mean[3], const T quat[4], const T log_scale[2], T opacity_logit,
                                      const PairCamera<T>& cam, ProjectedSurfel<T>* out, SurfelFrame<T>* frame) {
  SurfelFrame<T> f;
  MakeSurfelFrame(quat, log_scale, cam, &f);
  const T* W = cam.W;
  ProjectedSurfel<T>& s = *out;
  s.x0[0] = W[0] * mean[0] + W[1] * mean[1] + W[2] * mean[2] + cam.b[0];
  s.x0[1] = W[3] * mean[0] + W[4] * mean[1] + W[5] * mean[2] + cam.b[1];
  // A = [[a, b], [c, d]], columns s_u W t_u and s_v W t_v.
  const T a = f.scale[0] * f.wtu[0], c = f.scale[0] * f.wtu[1];
  const T b = f.scale[1] * f.wtv[0], d = f.scale[1] * f.wtv[1];
  const T det = a * d - b * c;
  const T frob2 = a * a + b * b + c * c + d * d;
  s.degenerate = MathAbs(det) <= T(kDegenerateDetRatio) * T(0.5) * frob2 ? 1 : 0;
  if (s.degenerate) {
    s.minv[0] = s.minv[1] = s.minv[2] = s.minv[3] = T(0);
  } else {
    const T inv_det = T(1) / det;
    s.minv[0] = d * inv_det;
    s.minv[1] = -b * inv_det;
    s.minv[2] = -c * inv_det;
    s.minv[3] = a * inv_det;
  }
  s.opacity = T(1) / (T(1) + MathExp(-opacity_logit));
  const T ratio = T(255) * s.opacity;
  s.rho_cut = ratio > T(1) ? T(2) * MathLog(ratio) : T(-1);
  s.value0 = Dot3(cam.value_axis, mean);
  s.value_uv[0] = f.scale[0] * Dot3(cam.value_axis, f.tu);
  s.value_uv[1] = f.scale[1] * Dot3(cam.value_axis, f.tv);
  for (int k = 0; k < 3; ++k) s.normal[k] = f.normal_sign * f.n[k];
  s.sort_depth = Dot3(cam.view_dir, mean);
  // Pixels with alpha >= kAlphaMin satisfy min(u^2 + v^2, |x - x0|^2 / sigma^2) <= rho_cut: they lie in the
  // ellipse x0 + A B(r) or in the disc of radius sigma r, with r = sqrt(rho_cut). The AABB of the union:
  const T r = s.rho_cut > T(0) ? MathSqrt(s.rho_cut) : T(0);
  const T r_lp = T(kLowPassSigmaPx) * r;
  s.half_extent[0] = MathMax(r * MathSqrt(a * a + b * b), r_lp);
  s.half_extent[1] = MathMax(r * MathSqrt(c * c + d * d), r_lp);
  if (frame != nullptr) *frame = f;
}

// ---- Per-(surfel, pixel) evaluation
// -----------------------------------------------------------------------------

template <typename T>
struct PairEval {
  T dx, dy;  // x - x0
  T u, v;    // intersection in surfel coordinates
  T g;       // G_hat
  T alpha;
  T value;      // rendered value of this surfel at this pixel
  int lowpass;  // 1 when the low-pass filter won (then value = value0)
  int clamped;  // 1 when alpha was clamped to kAlphaMax
};

// Evaluates surfel s at pixel (px, py) without branches (so that loops over pixels vectorise): e->alpha is 0
// when the pair is skipped, i.e. when rho > rho_cut or o G_hat < kAlphaMin.
template <typename T>
SATSPLAT_HD_INLINE void EvalPairBranchless(const ProjectedSurfel<T>& s, T px, T py, PairEval<T>* e) {
  const T dx = px - s.x0[0];
  const T dy = py - s.x0[1];
  const T u = s.minv[0] * dx + s.minv[1] * dy;
  const T v = s.minv[2] * dx + s.minv[3] * dy;
  const T rho3 = u * u + v * v;
  const T rho2 = (dx * dx + dy * dy) * T(1.0 / (kLowPassSigmaPx * kLowPassSigmaPx));
  const bool lowpass = (s.degenerate != 0) | (rho2 < rho3);  // bitwise: no branch
  const T rho = lowpass ? rho2 : rho3;
  const T g = PairWeight(rho);
  const T a = s.opacity * g;
  const bool keep = (rho <= s.rho_cut) & (a >= T(kAlphaMin));
  const bool clamped = a > T(kAlphaMax);
  e->dx = dx;
  e->dy = dy;
  e->u = u;
  e->v = v;
  e->g = g;
  e->alpha = keep ? (clamped ? T(kAlphaMax) : a) : T(0);
  e->lowpass = lowpass ? 1 : 0;
  e->clamped = clamped ? 1 : 0;
  e->value = lowpass ? s.value0 : s.value0 + s.value_uv[0] * u + s.value_uv[1] * v;
}

// Evaluates surfel s at pixel (px, py). Returns false when the pair is skipped (alpha < kAlphaMin).
template <typename T>
SATSPLAT_HD inline bool EvalPair(const ProjectedSurfel<T>& s, T px, T py, PairEval<T>* e) {
  EvalPairBranchless(s, px, py, e);
  return e->alpha > T(0);
}

// Gradient of the loss with respect to one surfel's projected quantities (the inputs of EvalPair).
template <typename T>
struct ProjectedGrad {
  T x0[2];
  T minv[4];
  T opacity;
  T value0;
  T value_uv[2];
  T normal[3];
};
// Number of scalars in ProjectedGrad (it is used as a flat record).
inline constexpr int kProjectedGradSize = 13;

template <typename T>
SATSPLAT_HD inline void ZeroProjectedGrad(ProjectedGrad<T>* g) {
  T* p = &g->x0[0];
  for (int k = 0; k < kProjectedGradSize; ++k) p[k] = T(0);
}

// Backward of EvalPair: given dL/dalpha and dL/dvalue of this pair, accumulates into g.
template <typename T>
SATSPLAT_HD inline void BackwardPair(const ProjectedSurfel<T>& s, const PairEval<T>& e, T dl_dalpha, T dl_dvalue,
                                     ProjectedGrad<T>* g) {
  T g_u = T(0), g_v = T(0), g_dx = T(0), g_dy = T(0);
  if (!e.clamped) {
    g->opacity += dl_dalpha * e.g;
    // alpha = o exp(-rho / 2)  ->  dalpha/drho = -alpha / 2
    const T dl_drho = T(-0.5) * s.opacity * e.g * dl_dalpha;
    if (e.lowpass) {
      const T k = T(2.0 / (kLowPassSigmaPx * kLowPassSigmaPx)) * dl_drho;
      g_dx += k * e.dx;
      g_dy += k * e.dy;
    } else {
      g_u += T(2) * e.u * dl_drho;
      g_v += T(2) * e.v * dl_drho;
    }
  }
  g->value0 += dl_dvalue;
  if (!e.lowpass) {
    g->value_uv[0] += dl_dvalue * e.u;
    g->value_uv[1] += dl_dvalue * e.v;
    g_u += dl_dvalue * s.value_uv[0];
    g_v += dl_dvalue * s.value_uv[1];
  }
  // (u, v) = minv (dx, dy)
  g->minv[0] += g_u * e.dx;
  g->minv[1] += g_u * e.dy;
  g->minv[2] += g_v * e.dx;
  g->minv[3] += g_v * e.dy;
  g_dx += s.minv[0] * g_u + s.minv[2] * g_v;
  g_dy += s.minv[1] * g_u + s.minv[3] * g_v;
  // (dx, dy) = x - x0
  g->x0[0] -= g_dx;
  g->x0[1] -= g_dy;
}

// Backward of ProjectSurfel: maps dL/d(projected quantities) to dL/d(parameters) and dL/db (accumulated).
// The sort depth and the AABB are piecewise constant and carry no gradient.
// The same with the forward's projection `s` of this surfel (ProjectSurfel on the same inputs) given: only the
// frame is recomputed.
template <typename T>
SATSPLAT_HD inline void BackwardProjectedSurfel(const ProjectedSurfel<T>& s, const T quat[4], const T log_scale[2],
                                                const PairCamera<T>& cam, const ProjectedGrad<T>& g, T g_mean[3],
                                                T g_quat[4], T g_log_scale[2], T* g_logit, T g_b[2]);

template <typename T>
SATSPLAT_HD inline void BackwardProjectSurfel(const T mean[3], const T quat[4], const T log_scale[2],
                                              T opacity_logit, const PairCamera<T>& cam, const ProjectedGrad<T>& g,
                                              T g_mean[3], T g_quat[4], T g_log_scale[2], T* g_logit, T g_b[2]) {
  ProjectedSurfel<T> s;
  ProjectSurfel(mean, quat, log_scale, opacity_logit, cam, &s, static_cast<SurfelFrame<T>*>(nullptr));
  BackwardProjectedSurfel(s, quat, log_scale, cam, g, g_mean, g_quat, g_log_scale, g_logit, g_b);
}

template <typename T>
SATSPLAT_HD inline void BackwardProjectedSurfel(const ProjectedSurfel<T>& s, const T quat[4], const T log_scale[2],
                                                const PairCamera<T>& cam, const ProjectedGrad<T>& g, T g_mean[3],
                                                T g_quat[4], T g_log_scale[2], T* g_logit, T g_b[2]) {
  SurfelFrame<T> f;
  MakeSurfelFrame(quat, log_scale, cam, &f);
  const T* W = cam.W;
  const T* axis = cam.value_axis;
  // x0 = W p + b
  for (int k = 0; k < 3; ++k) g_mean[k] += W[k] * g.x0[0] + W[3 + k] * g.x0[1];
  g_b[0] += g.x0[0];
  g_b[1] += g.x0[1];
  // value0 = axis . p
  for (int k = 0; k < 3; ++k) g_mean[k] += axis[k] * g.value0;
  // opacity = sigmoid(logit)
  *g_logit += g.opacity * s.opacity * (T(1) - s.opacity);

  T g_tu[3] = {T(0), T(0), T(0)}, g_tv[3] = {T(0), T(0), T(0)}, g_n[3];
  T g_scale[2] = {T(0), T(0)};
  // normal = sign n
  for (int k = 0; k < 3; ++k) g_n[k] = f.normal_sign * g.normal[k];
  // value_uv = (s_u axis . t_u, s_v axis . t_v)
  g_scale[0] += g.value_uv[0] * Dot3(axis, f.tu);
  g_scale[1] += g.value_uv[1] * Dot3(axis, f.tv);
  for (int k = 0; k < 3; ++k) {
    g_tu[k] += g.value_uv[0] * f.scale[0] * axis[k];
    g_tv[k] += g.value_uv[1] * f.scale[1] * axis[k];
  }
  if (!s.degenerate) {
    // minv = A^-1  ->  dL/dA = -minv^T (dL/dminv) minv^T
    const T* m = s.minv;
    const T* gm = g.minv;
    // P = gm * m^T  (2x2, row-major), then gA = -(m^T P)
    const T p00 = gm[0] * m[0] + gm[1] * m[1];
    const T p01 = gm[0] * m[2] + gm[1] * m[3];
    const T p10 = gm[2] * m[0] + gm[3] * m[1];
    const T p11 = gm[2] * m[2] + gm[3] * m[3];
    const T ga = -(m[0] * p00 + m[2] * p10);  // dA[0][0]
    const T gb = -(m[0] * p01 + m[2] * p11);  // dA[0][1]
    const T gc = -(m[1] * p00 + m[3] * p10);  // dA[1][0]
    const T gd = -(m[1] * p01 + m[3] * p11);  // dA[1][1]
    // A column 0 = s_u W t_u: (a, c); column 1 = s_v W t_v: (b, d)
    g_scale[0] += ga * f.wtu[0] + gc * f.wtu[1];
    g_scale[1] += gb * f.wtv[0] + gd * f.wtv[1];
    for (int k = 0; k < 3; ++k) {
      g_tu[k] += f.scale[0] * (W[k] * ga + W[3 + k] * gc);
      g_tv[k] += f.scale[1] * (W[k] * gb + W[3 + k] * gd);
    }
  }
  g_log_scale[0] += g_scale[0] * f.scale[0];
  g_log_scale[1] += g_scale[1] * f.scale[1];
  T g_qn[4] = {T(0), T(0), T(0), T(0)};
  QuatColumnsBackward(f.qn, g_tu, g_tv, g_n, g_qn);
  // qn = q / |q|  ->  dL/dq = (g - qn (qn . g)) / |q|
  if (f.qnorm > T(0)) {
    const T dot = g_qn[0] * f.qn[0] + g_qn[1] * f.qn[1] + g_qn[2] * f.qn[2] + g_qn[3] * f.qn[3];
    for (int k = 0; k < 4; ++k) g_quat[k] += (g_qn[k] - f.qn[k] * dot) / f.qnorm;
  }
}

// ---- Binning (the tiled CPU rasterizer and the CUDA backend bin with the same bounds and order) ---------------

// Extra pixels around a surfel's AABB when binning and clipping, so that float rounding of the AABB never drops
// a pair with alpha >= kAlphaMin (cost: a few more rejected pairs).
inline constexpr double kBinMarginPx = 1.0;

// The pixels [c0, c1] x [r0, r1] (inclusive) of [col_lo, col_hi] x [row_lo, row_hi] that surfel s may touch with
// alpha >= kAlphaMin: its AABB widened by kBinMarginPx, in double. False (and nothing written) when none.
template <typename T>
SATSPLAT_HD inline bool SurfelPixelBounds(const ProjectedSurfel<T>& s, int col_lo, int col_hi, int row_lo,
                                          int row_hi, int* c0, int* c1, int* r0, int* r1) {
  if (!(s.rho_cut > T(0))) return false;
  const double hx = static_cast<double>(s.half_extent[0]) + kBinMarginPx;
  const double hy = static_cast<double>(s.half_extent[1]) + kBinMarginPx;
  const double x0 = static_cast<double>(s.x0[0]), y0 = static_cast<double>(s.x0[1]);
  const double c_lo = ceil(x0 - hx), c_hi = floor(x0 + hx), r_lo = ceil(y0 - hy), r_hi = floor(y0 + hy);
  const double lo_c = static_cast<double>(col_lo) < c_lo ? c_lo : static_cast<double>(col_lo);
  const double hi_c = c_hi < static_cast<double>(col_hi) ? c_hi : static_cast<double>(col_hi);
  const double lo_r = static_cast<double>(row_lo) < r_lo ? r_lo : static_cast<double>(row_lo);
  const double hi_r = r_hi < static_cast<double>(row_hi) ? r_hi : static_cast<double>(row_hi);
  if (!(lo_c <= hi_c) || !(lo_r <= hi_r)) return false;
  *c0 = static_cast<int>(lo_c);
  *c1 = static_cast<int>(hi_c);
  *r0 = static_cast<int>(lo_r);
  *r1 = static_cast<int>(hi_r);
  return true;
}

// Order-preserving unsigned image of a float or double: a < b exactly when OrderedBits(a) < OrderedBits(b);
// -0 maps like +0 (they compare equal, so that ties fall back to the index as in the dense reference). The key
// of the centre-depth sort.
SATSPLAT_HD inline std::uint32_t OrderedBits(float v) {
  if (v == 0.0f) v = 0.0f;
  std::uint32_t u;
  memcpy(&u, &v, sizeof u);
  constexpr std::uint32_t kSign = 0x80000000u;
  return (u & kSign) != 0 ? ~u : (u | kSign);
}
SATSPLAT_HD inline std::uint64_t OrderedBits(double v) {
  if (v == 0.0) v = 0.0;
  std::uint64_t u;
  memcpy(&u, &v, sizeof u);
  constexpr std::uint64_t kSign = 0x8000000000000000ull;
  return (u & kSign) != 0 ? ~u : (u | kSign);
}

}  // namespace satsplat::splat
