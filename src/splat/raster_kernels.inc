// The per-tile forward and backward loops of the CPU rasterizer (internal to rasterizer.cc).
//
// rasterizer.cc includes this file twice: once for the baseline x86-64 target and once under
// `#pragma GCC target("avx2,fma")`, each time inside its own namespace (SATSPLAT_KERNEL_NS), and picks one at run
// time from the CPU's features. The AVX2 copy defines SATSPLAT_KERNEL_VECTOR_SPANS: its float tile loops are
// explicit 8-lane vector code (ForwardGroup8, BackwardGroup8); the baseline copy and every double path run the
// scalar span loops (ForwardSpan, BackwardSpan), the reference the vector code is tested against.
// Everything here is templates, so each copy is compiled with the target in force where it is included.

// NOLINTBEGIN(build/include_order)
namespace SATSPLAT_KERNEL_NS {

// Per-row column span of the pixels where alpha >= kAlphaMin is possible: the union (hull) of the ellipse
// u^2 + v^2 <= rho_cut and of the low-pass disc |x - x0|^2 <= sigma^2 rho_cut on that row. Evaluating only
// these pixels visits about pi/4 of the AABB for a round footprint and much less for a slanted thin one; it
// never drops a pair that EvalPair would keep (kSpanMarginPx covers rounding).
constexpr double kSpanMarginPx = 0.05;

struct RowSpanner {
  double x0, y0, a, inv_a, b_per_dy, c_per_dy2, rho_cut, disc_r2;
  bool degenerate;

  template <typename T>
  explicit RowSpanner(const ProjectedSurfel<T>& s) {
    const double m0 = s.minv[0], m1 = s.minv[1], m2 = s.minv[2], m3 = s.minv[3];
    x0 = static_cast<double>(s.x0[0]);
    y0 = static_cast<double>(s.x0[1]);
    a = m0 * m0 + m2 * m2;
    b_per_dy = m0 * m1 + m2 * m3;
    c_per_dy2 = m1 * m1 + m3 * m3;
    rho_cut = static_cast<double>(s.rho_cut);
    disc_r2 = kLowPassSigmaPx * kLowPassSigmaPx * rho_cut;
    degenerate = s.degenerate != 0 || !(a > 0.0);
    inv_a = degenerate ? 0.0 : 1.0 / a;  // the roots below within an ulp of the quotient: kSpanMarginPx covers it
  }

  // Clips [*lo, *hi] to the span of row `row`; false when the row is empty.
  bool Clip(int row, int* lo, int* hi) const {
    const double dy = row - y0;
    double span_lo = 1.0, span_hi = -1.0;  // empty
    const double disc = disc_r2 - dy * dy;
    if (disc >= 0.0) {
      const double h = std::sqrt(disc);
      span_lo = x0 - h;
      span_hi = x0 + h;
    }
    if (!degenerate) {
      // a dx^2 + 2 b dx + c <= rho_cut
      const double b = b_per_dy * dy, c = c_per_dy2 * dy * dy;
      const double q = b * b - a * (c - rho_cut);
      if (q >= 0.0) {
        const double r = std::sqrt(q);
        const double e_lo = x0 + (-b - r) * inv_a, e_hi = x0 + (-b + r) * inv_a;
        if (span_lo > span_hi) {
          span_lo = e_lo;
          span_hi = e_hi;
        } else {
          span_lo = std::min(span_lo, e_lo);
          span_hi = std::max(span_hi, e_hi);
        }
      }
    }
    if (span_lo > span_hi) return false;
    const double l = std::max(static_cast<double>(*lo), std::ceil(span_lo - kSpanMarginPx));
    const double h = std::min(static_cast<double>(*hi), std::floor(span_hi + kSpanMarginPx));
    if (!(l <= h)) return false;
    *lo = static_cast<int>(l);
    *hi = static_cast<int>(h);
    return true;
  }
};

struct TileBox {
  int c0, r0, c1, r1;  // c1, r1 exclusive
  int tw() const { return c1 - c0; }
  int npx() const { return (c1 - c0) * (r1 - r0); }
};

TileBox MakeTileBox(int tile, int tiles_x, int width, int height) {
  const int tx = tile % tiles_x, ty = tile / tiles_x;
  TileBox b{tx * kTileSize, ty * kTileSize, 0, 0};
  b.c1 = std::min(b.c0 + kTileSize, width);
  b.r1 = std::min(b.r0 + kTileSize, height);
  return b;
}

// A surfel's pixel rect in the image (binned with it) clipped to a tile: the same pixels as SurfelRect on the
// tile's bounds, since those lie inside the image's.
inline PixelRect ClipToBox(const PixelRect& r, const TileBox& box) {
  return PixelRect{std::max(r.c0, box.c0), std::min(r.c1, box.c1 - 1), std::max(r.r0, box.r0),
                   std::min(r.r1, box.r1 - 1)};
}

constexpr int kTilePixels = kTileSize * kTileSize;
// Feature channel counts with a compile-time specialised kernel (the albedo case); others use the generic one.
constexpr int kSpecialisedChannels = 3;
// The kernels' channel parameter kC: kSpecialisedChannels, 0 = the surfels' channel count at run time, or
// kNoFeatures = no feature read or written (a render without features, such as the sun view's altitude, and a
// backward without feature gradients): the per-pair work then skips the channels altogether.
constexpr int kNoFeatures = -1;
template <int kC>
constexpr int FeatureCount(int channels) {
  return kC > 0 ? kC : (kC == kNoFeatures ? 0 : channels);
}

// Per-tile, per-pixel state of the forward (one per thread), structure of arrays over the tile's pixels.
template <typename T>
struct ForwardScratch {
  std::vector<T> trans, feat, val, val2, nrm, med;
  std::vector<int> ncontrib, medrank, done;
  void Reset(int channels) {
    constexpr std::size_t kPx = kTilePixels;
    trans.assign(kPx, T(1));
    feat.assign(kPx * static_cast<std::size_t>(channels), T(0));
    val.assign(kPx, T(0));
    val2.assign(kPx, T(0));
    nrm.assign(3 * kPx, T(0));
    med.assign(kPx, T(0));
    ncontrib.assign(kPx, 0);
    medrank.assign(kPx, -1);
    done.assign(kPx, 0);
  }
};

// Blends one surfel into the pixels [j0, j0 + len) of one tile row (pixel-independent, so it vectorises).
// kC > 0: compile-time channel count; kC == 0: `channels` at run time. kExtras: normal, z^2 and median.
// Returns the number of pixels that reached the early stop.
template <typename T, int kC, bool kExtras>
int ForwardSpan(const ProjectedSurfel<T>& surfel, const T* f, int channels, int rank, T px0, T py, int j0, int len,
                ForwardScratch<T>* sc) {
  const ProjectedSurfel<T>& s = surfel;
  const int nc = FeatureCount<kC>(channels);
  T* trans = sc->trans.data() + j0;
  T* val = sc->val.data() + j0;
  T* feat = sc->feat.data() + j0;
  int* ncontrib = sc->ncontrib.data() + j0;
  int* done = sc->done.data() + j0;
  T* val2 = sc->val2.data() + j0;
  T* nrm = sc->nrm.data() + j0;
  T* med = sc->med.data() + j0;
  int* medrank = sc->medrank.data() + j0;
  T fl[kC > 0 ? kC : 1];
  if constexpr (kC > 0)
    for (int c = 0; c < kC; ++c) fl[c] = f[c];
  int stopped = 0;
#pragma omp simd reduction(+ : stopped)
  for (int j = 0; j < len; ++j) {
    PairEval<T> e;
    EvalPairBranchless(s, px0 + static_cast<T>(j), py, &e);
    const T t_before = trans[j];
    const T t_after = t_before * (T(1) - e.alpha);
    const bool ok = (e.alpha > T(0)) & (done[j] == 0);
    const bool stop = ok & (t_after < T(kTransmittanceMin));
    const bool blend = ok & !stop;
    stopped += stop ? 1 : 0;
    done[j] = stop ? 1 : done[j];
    const T w = blend ? e.alpha * t_before : T(0);
    if constexpr (kC > 0) {
      for (int c = 0; c < kC; ++c) feat[c * kTilePixels + j] += w * fl[c];
    } else if constexpr (kC == 0) {
      for (int c = 0; c < nc; ++c) feat[c * kTilePixels + j] += w * f[c];
    }
    val[j] += w * e.value;
    if constexpr (kExtras) {
      val2[j] += w * e.value * e.value;
      for (int c = 0; c < 3; ++c) nrm[c * kTilePixels + j] += w * s.normal[c];
      const bool is_median = blend & (t_before > T(0.5));
      med[j] = is_median ? e.value : med[j];
      medrank[j] = is_median ? rank : medrank[j];
    }
    trans[j] = blend ? t_after : t_before;
    ncontrib[j] = blend ? rank + 1 : ncontrib[j];
  }
  return stopped;
}

#if defined(SATSPLAT_KERNEL_VECTOR_SPANS)
// ---- Explicit 8-lane float spans (the AVX2 copy only; the baseline copy keeps the scalar loops above as the
// reference they are tested against). GCC vector extensions: one surfel against 8 pixels of a tile row, the lanes
// outside the span masked off (a lane outside the span does nothing, as EvalPair keeps no pixel outside it). The
// arithmetic is ForwardSpan's and EvalPairBranchless's, operation for operation.
#define SATSPLAT_VECTOR_INLINE inline __attribute__((always_inline))
using V8f = float __attribute__((vector_size(32)));
using V8i = int __attribute__((vector_size(32)));
constexpr int kLanes = 8;
static_assert(kTileSize == 2 * kLanes, "a tile row is two 8-lane groups");

inline V8f Load8(const float* p) {
  V8f v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
inline V8i Load8(const int* p) {
  V8i v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
inline void Store8(float* p, V8f v) { __builtin_memcpy(p, &v, sizeof v); }
inline void Store8(int* p, V8i v) { __builtin_memcpy(p, &v, sizeof v); }
inline V8f Splat(float x) { return V8f{x, x, x, x, x, x, x, x}; }
inline V8i Splat(int x) { return V8i{x, x, x, x, x, x, x, x}; }

// FastExpNonPositive on 8 lanes.
SATSPLAT_VECTOR_INLINE V8f FastExpNonPositive8(V8f x) {
  x = x < Splat(-87.0f) ? Splat(-87.0f) : x;
  const V8f t = x * 1.44269504088896341f;
  const V8f r = (t + 12582912.0f) - 12582912.0f;
  const V8f f = t - r;
  V8f p = Splat(1.5403530393381608e-4f);
  p = p * f + 1.3333558146428443e-3f;
  p = p * f + 9.6181291076284772e-3f;
  p = p * f + 5.5504108664821580e-2f;
  p = p * f + 2.4022650695910071e-1f;
  p = p * f + 6.9314718055994531e-1f;
  p = p * f + 1.0f;
  const V8i bits = (__builtin_convertvector(r, V8i) + 127) << 23;
  V8f scale;
  __builtin_memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

// EvalPairBranchless on 8 pixels (px0 + lane, py).
struct PairEval8 {
  V8f dx, u, v, g, alpha, value;
  float dy;
  V8i lowpass, clamped;  // lane masks (-1 true, 0 false)
};

SATSPLAT_VECTOR_INLINE void EvalPair8(const ProjectedSurfel<float>& s, float px0, float py, PairEval8* e) {
  const V8f lane = {0.0f, 1.0f, 2.0f, 3.0f, 4.0f, 5.0f, 6.0f, 7.0f};
  const V8f dx = (Splat(px0) + lane) - s.x0[0];
  const float dy = py - s.x0[1];
  const V8f u = s.minv[0] * dx + s.minv[1] * dy;
  const V8f v = s.minv[2] * dx + s.minv[3] * dy;
  const V8f rho3 = u * u + v * v;
  const V8f rho2 = (dx * dx + dy * dy) * static_cast<float>(1.0 / (kLowPassSigmaPx * kLowPassSigmaPx));
  const V8i lowpass = Splat(s.degenerate != 0 ? -1 : 0) | (rho2 < rho3);
  const V8f rho = lowpass ? rho2 : rho3;
  const V8f g = FastExpNonPositive8(-0.5f * rho);
  const V8f a = s.opacity * g;
  const V8i keep = (rho <= s.rho_cut) & (a >= static_cast<float>(kAlphaMin));
  const V8i clamped = a > static_cast<float>(kAlphaMax);
  e->dx = dx;
  e->dy = dy;
  e->u = u;
  e->v = v;
  e->g = g;
  e->alpha = keep ? (clamped ? Splat(static_cast<float>(kAlphaMax)) : a) : Splat(0.0f);
  e->lowpass = lowpass;
  e->clamped = clamped;
  e->value = lowpass ? Splat(s.value0) : s.value0 + s.value_uv[0] * u + s.value_uv[1] * v;
}

// Lanes jlo..jhi of the group starting at column lane 0 (masks).
inline V8i LaneMask(int jlo, int jhi) {
  const V8i lane = {0, 1, 2, 3, 4, 5, 6, 7};
  return (lane >= jlo) & (lane <= jhi);
}

// Calls fn(g0, jlo, jhi) for the 8-lane groups that cover the tile-row columns [lo, hi]: one group starting at
// min(lo, kTileSize - kLanes) when the span fits in it, else the row's two groups.
template <typename Fn>
SATSPLAT_VECTOR_INLINE void ForEachGroup(int lo, int hi, Fn&& fn) {
  const int start = std::min(lo, kTileSize - kLanes);
  if (hi < start + kLanes) {
    fn(start, lo - start, hi - start);
    return;
  }
  fn(0, lo, kLanes - 1);
  fn(kLanes, 0, hi - kLanes);
}

// ForwardSpan on the lanes jlo..jhi of the 8 pixels [j0, j0 + 8) of a tile row (px0: the column of lane 0).
template <int kC, bool kExtras>
SATSPLAT_VECTOR_INLINE int ForwardGroup8(const ProjectedSurfel<float>& s, const float* f, int channels, int rank,
                                         float px0, float py, int j0, int jlo, int jhi,
                                         ForwardScratch<float>* sc) {
  const int nc = FeatureCount<kC>(channels);
  PairEval8 e;
  EvalPair8(s, px0, py, &e);
  float* trans = sc->trans.data() + j0;
  int* done_p = sc->done.data() + j0;
  const V8f t_before = Load8(trans);
  const V8i done = Load8(done_p);
  const V8f t_after = t_before * (1.0f - e.alpha);
  const V8i ok = LaneMask(jlo, jhi) & (e.alpha > 0.0f) & (done == 0);
  const V8i stop = ok & (t_after < static_cast<float>(kTransmittanceMin));
  const V8i blend = ok & ~stop;
  Store8(done_p, stop ? Splat(1) : done);
  const V8f w = blend ? e.alpha * t_before : Splat(0.0f);
  for (int c = 0; c < nc; ++c) {
    float* feat = sc->feat.data() + c * kTilePixels + j0;
    Store8(feat, Load8(feat) + w * f[c]);
  }
  float* val = sc->val.data() + j0;
  Store8(val, Load8(val) + w * e.value);
  if constexpr (kExtras) {
    float* val2 = sc->val2.data() + j0;
    Store8(val2, Load8(val2) + w * e.value * e.value);
    for (int c = 0; c < 3; ++c) {
      float* nrm = sc->nrm.data() + c * kTilePixels + j0;
      Store8(nrm, Load8(nrm) + w * s.normal[c]);
    }
    const V8i is_median = blend & (t_before > 0.5f);
    float* med = sc->med.data() + j0;
    int* medrank = sc->medrank.data() + j0;
    Store8(med, is_median ? e.value : Load8(med));
    Store8(medrank, is_median ? Splat(rank) : Load8(medrank));
  }
  Store8(trans, blend ? t_after : t_before);
  int* ncontrib = sc->ncontrib.data() + j0;
  Store8(ncontrib, blend ? Splat(rank + 1) : Load8(ncontrib));
  int stopped = 0;
  for (int k = 0; k < kLanes; ++k) stopped += stop[k] != 0 ? 1 : 0;
  return stopped;
}
#endif  // SATSPLAT_KERNEL_VECTOR_SPANS

template <typename T, int kC, bool kExtras>
std::int64_t ForwardTile(const Surfels<T>& surfels, int tile, int width, int height, const RenderOptions& options,
                         RenderState<T>* st, RenderOutputs<T>* out, ForwardScratch<T>* sc) {
  const int channels = surfels.channels();
  const TileBox box = MakeTileBox(tile, st->tiles_x, width, height);
  const bool need_val2 = options.distortion;
  const int begin = st->tile_begin[tile], end = st->tile_begin[tile + 1];
  if (begin == end) {
    // No surfel: the outputs keep their zero fill (AllocateOutputs); only the state has other empty values.
    for (int row = box.r0; row < box.r1; ++row) {
      const std::size_t g0 = static_cast<std::size_t>(row) * width + box.c0;
      std::fill_n(st->final_transmittance.begin() + static_cast<std::ptrdiff_t>(g0), box.tw(), T(1));
      std::fill_n(st->n_contrib.begin() + static_cast<std::ptrdiff_t>(g0), box.tw(), 0);
      std::fill_n(st->median_rank.begin() + static_cast<std::ptrdiff_t>(g0), box.tw(), -1);
      if (need_val2) {
        std::fill_n(st->blended_depth.begin() + static_cast<std::ptrdiff_t>(g0), box.tw(), T(0));
        std::fill_n(st->blended_depth2.begin() + static_cast<std::ptrdiff_t>(g0), box.tw(), T(0));
      }
    }
    return 0;
  }
  sc->Reset(channels);
  int active = box.npx();
  // Pixels not yet stopped per tile row: a surfel skips rows that are finished (opaque surfaces stop early).
  int row_active[kTileSize];
  for (int r = 0; r < kTileSize; ++r) row_active[r] = box.r0 + r < box.r1 ? box.tw() : 0;
  std::int64_t pairs = 0;
  for (int k = begin; k < end && active > 0; ++k) {
    const ProjectedSurfel<T>& s = st->binned[k];
    const PixelRect r = ClipToBox(st->binned_rect[k], box);
    if (r.empty()) continue;
    const T* f = st->binned_features.data() + static_cast<std::ptrdiff_t>(k) * FeatureCount<kC>(channels);
    const RowSpanner spanner(s);
    for (int row = r.r0; row <= r.r1; ++row) {
      if (row_active[row - box.r0] == 0) continue;
      int lo = r.c0, hi = r.c1;
      if (!spanner.Clip(row, &lo, &hi)) continue;
      pairs += hi - lo + 1;
      int stopped = 0;
#if defined(SATSPLAT_KERNEL_VECTOR_SPANS)
      if constexpr (std::is_same_v<T, float>) {
        const int row_offset = (row - box.r0) * kTileSize;
        ForEachGroup(lo - box.c0, hi - box.c0, [&](int g0, int jlo, int jhi) {
          stopped += ForwardGroup8<kC, kExtras>(s, f, channels, k - begin, static_cast<float>(box.c0 + g0),
                                                static_cast<float>(row), row_offset + g0, jlo, jhi, sc);
        });
      } else
#endif
      {
        stopped = ForwardSpan<T, kC, kExtras>(s, f, channels, k - begin, static_cast<T>(lo), static_cast<T>(row),
                                              (row - box.r0) * kTileSize + (lo - box.c0), hi - lo + 1, sc);
      }
      row_active[row - box.r0] -= stopped;
      active -= stopped;
    }
  }
  // Write the tile out (scratch rows have stride kTileSize).
  for (int row = box.r0; row < box.r1; ++row) {
    for (int col = box.c0; col < box.c1; ++col) {
      const int p = (row - box.r0) * kTileSize + (col - box.c0);
      const std::size_t gp = static_cast<std::size_t>(row) * width + col;
      st->final_transmittance[gp] = sc->trans[p];
      st->n_contrib[gp] = sc->ncontrib[p];
      st->median_rank[gp] = sc->medrank[p];
      const T a = T(1) - sc->trans[p];
      if (need_val2) {
        st->blended_depth[gp] = sc->val[p];
        st->blended_depth2[gp] = sc->val2[p];
      }
      if (options.features)
        for (int c = 0; c < channels; ++c) out->features.at(c, row, col) = sc->feat[c * kTilePixels + p];
      if (options.depth) out->depth.at(0, row, col) = sc->val[p];
      if (options.alpha) out->alpha.at(0, row, col) = a;
      if (options.normal)
        for (int c = 0; c < 3; ++c) out->normal.at(c, row, col) = sc->nrm[c * kTilePixels + p];
      if (options.distortion) out->distortion.at(0, row, col) = T(2) * (a * sc->val2[p] - sc->val[p] * sc->val[p]);
      if (options.median) out->median.at(0, row, col) = sc->med[p];
    }
  }
  return pairs;
}

template <typename T, int kC, bool kExtras>
std::int64_t ForwardAllTiles(const Surfels<T>& surfels, int width, int height, const RenderOptions& options,
                             RenderState<T>* st, RenderOutputs<T>* out) {
  const int tiles = st->tiles_x * st->tiles_y;
  std::int64_t pairs = 0;
#pragma omp parallel reduction(+ : pairs) if (tiles >= kMinParallelTiles)
  {
    ForwardScratch<T> sc;
#pragma omp for schedule(dynamic, 1)
    for (int tile = 0; tile < tiles; ++tile)
      pairs += ForwardTile<T, kC, kExtras>(surfels, tile, width, height, options, st, out, &sc);
  }
  return pairs;
}

// Per-tile, per-pixel state of the backward (one per thread); rows have stride kTileSize.
template <typename T>
struct BackwardScratch {
  std::vector<T> trans, acc, g_val, g_val2, g_alpha, g_med, g_nrm, g_feat, d_feat;
  std::vector<int> ncontrib, medrank;
  void Reset(int channels) {
    constexpr std::size_t kPx = kTilePixels;
    trans.assign(kPx, T(0));
    acc.assign(kPx, T(0));
    g_val.assign(kPx, T(0));
    g_val2.assign(kPx, T(0));
    g_alpha.assign(kPx, T(0));
    g_med.assign(kPx, T(0));
    g_nrm.assign(3 * kPx, T(0));
    g_feat.assign(kPx * static_cast<std::size_t>(channels), T(0));
    d_feat.assign(static_cast<std::size_t>(channels), T(0));
    ncontrib.assign(kPx, 0);
    medrank.assign(kPx, -1);
  }
};

template <typename T>
T PixelOr0(const Image<T>& img, int c, int row, int col) {
  return img.empty() ? T(0) : img.at(c, row, col);
}

// Back-to-front step of one surfel over the pixels [j0, j0 + len) of one tile row: recovers each pixel's
// transmittance before the surfel, accumulates the surfel's gradient (a reduction over the pixels, so it
// vectorises) into pg and d_feat.
template <typename T, int kC, bool kExtras>
void BackwardSpan(const ProjectedSurfel<T>& surfel, const T* f, int channels, int rank, T px0, T py, int j0,
                  int len, BackwardScratch<T>* sc, ProjectedGrad<T>* pg, T* d_feat) {
  const ProjectedSurfel<T>& s = surfel;
  const int nc = FeatureCount<kC>(channels);
  T* trans = sc->trans.data() + j0;
  T* acc = sc->acc.data() + j0;
  const T* g_val = sc->g_val.data() + j0;
  const T* g_val2 = sc->g_val2.data() + j0;
  const T* g_alpha = sc->g_alpha.data() + j0;
  const T* g_med = sc->g_med.data() + j0;
  const T* g_nrm = sc->g_nrm.data() + j0;
  const T* g_feat = sc->g_feat.data() + j0;
  const int* ncontrib = sc->ncontrib.data() + j0;
  const int* medrank = sc->medrank.data() + j0;
  const T inv_lp_var2 = T(2.0 / (kLowPassSigmaPx * kLowPassSigmaPx));
  T fl[kC > 0 ? kC : 1];
  if constexpr (kC > 0)
    for (int c = 0; c < kC; ++c) fl[c] = f[c];
  T gx0 = 0, gy0 = 0, gm0 = 0, gm1 = 0, gm2 = 0, gm3 = 0, gop = 0, gv0 = 0, gvu = 0, gvv = 0;
  T gn0 = 0, gn1 = 0, gn2 = 0, df0 = 0, df1 = 0, df2 = 0;
  static_assert(kC == 0 || kC == 3 || kC == kNoFeatures, "the specialised backward kernel handles 3 channels");
#pragma omp simd reduction(+ : gx0, gy0, gm0, gm1, gm2, gm3, gop, gv0, gvu, gvv, gn0, gn1, gn2, df0, df1, df2)
  for (int j = 0; j < len; ++j) {
    PairEval<T> e;
    EvalPairBranchless(s, px0 + static_cast<T>(j), py, &e);
    const bool valid = (e.alpha > T(0)) & (rank < ncontrib[j]);
    const T alpha = valid ? e.alpha : T(0);
    const T inv_one_minus = T(1) / (T(1) - alpha);
    const T t_before = trans[j] * inv_one_minus;
    const T w = alpha * t_before;
    T dot = g_alpha[j] + g_val[j] * e.value;
    if constexpr (kC > 0) {
      for (int c = 0; c < kC; ++c) dot += g_feat[c * kTilePixels + j] * fl[c];
    } else if constexpr (kC == 0) {
      for (int c = 0; c < nc; ++c) dot += g_feat[c * kTilePixels + j] * f[c];
    }
    T dl_dvalue = w * g_val[j];
    if constexpr (kExtras) {
      dot += g_val2[j] * e.value * e.value + g_nrm[j] * s.normal[0] + g_nrm[kTilePixels + j] * s.normal[1] +
             g_nrm[2 * kTilePixels + j] * s.normal[2];
      dl_dvalue += T(2) * w * g_val2[j] * e.value + ((valid & (rank == medrank[j])) ? g_med[j] : T(0));
      gn0 += w * g_nrm[j];
      gn1 += w * g_nrm[kTilePixels + j];
      gn2 += w * g_nrm[2 * kTilePixels + j];
    }
    const T dl_dalpha = valid ? t_before * dot - acc[j] * inv_one_minus : T(0);
    acc[j] += w * dot;
    trans[j] = t_before;
    if constexpr (kC > 0) {
      df0 += w * g_feat[j];
      df1 += w * g_feat[kTilePixels + j];
      df2 += w * g_feat[2 * kTilePixels + j];
    }
    // BackwardPair, branch-free.
    const T live = e.clamped ? T(0) : dl_dalpha;
    gop += live * e.g;
    const T dl_drho = T(-0.5) * s.opacity * e.g * live;
    const bool lp = e.lowpass != 0;
    T g_u = lp ? T(0) : T(2) * e.u * dl_drho + dl_dvalue * s.value_uv[0];
    T g_v = lp ? T(0) : T(2) * e.v * dl_drho + dl_dvalue * s.value_uv[1];
    gv0 += dl_dvalue;
    gvu += lp ? T(0) : dl_dvalue * e.u;
    gvv += lp ? T(0) : dl_dvalue * e.v;
    gm0 += g_u * e.dx;
    gm1 += g_u * e.dy;
    gm2 += g_v * e.dx;
    gm3 += g_v * e.dy;
    const T k_lp = lp ? inv_lp_var2 * dl_drho : T(0);
    gx0 -= k_lp * e.dx + s.minv[0] * g_u + s.minv[2] * g_v;
    gy0 -= k_lp * e.dy + s.minv[1] * g_u + s.minv[3] * g_v;
  }
  pg->x0[0] += gx0;
  pg->x0[1] += gy0;
  pg->minv[0] += gm0;
  pg->minv[1] += gm1;
  pg->minv[2] += gm2;
  pg->minv[3] += gm3;
  pg->opacity += gop;
  pg->value0 += gv0;
  pg->value_uv[0] += gvu;
  pg->value_uv[1] += gvv;
  pg->normal[0] += gn0;
  pg->normal[1] += gn1;
  pg->normal[2] += gn2;
  if constexpr (kC > 0) {
    d_feat[0] += df0;
    d_feat[1] += df1;
    d_feat[2] += df2;
  } else if constexpr (kC == 0) {
    // Generic channel count: a second, scalar pass for the feature gradients (weights recomputed exactly as
    // above from the transmittances now restored to their values before this surfel).
    for (int j = 0; j < len; ++j) {
      PairEval<T> e;
      EvalPairBranchless(s, px0 + static_cast<T>(j), py, &e);
      if (!(e.alpha > T(0) && rank < ncontrib[j])) continue;
      const T w = e.alpha * trans[j];
      for (int c = 0; c < nc; ++c) d_feat[c] += w * g_feat[c * kTilePixels + j];
    }
  }
}

#if defined(SATSPLAT_KERNEL_VECTOR_SPANS)
// Pairwise sums of neighbouring lanes of x and y, AVX's in-lane hadd: (x0+x1, x2+x3, y0+y1, y2+y3, x4+x5, ...).
SATSPLAT_VECTOR_INLINE V8f PairSums(V8f x, V8f y) {
  return __builtin_shuffle(x, y, V8i{0, 2, 8, 10, 4, 6, 12, 14}) +
         __builtin_shuffle(x, y, V8i{1, 3, 9, 11, 5, 7, 13, 15});
}

// Lane k of the result is the sum of the lanes of a[k] (a transposing reduction: 7 pairwise-sum steps and one
// add for 8 sums, in a fixed order).
SATSPLAT_VECTOR_INLINE V8f SumEach(const V8f a[kLanes]) {
  const V8f t0 = PairSums(a[0], a[1]), t1 = PairSums(a[2], a[3]);
  const V8f t2 = PairSums(a[4], a[5]), t3 = PairSums(a[6], a[7]);
  const V8f u0 = PairSums(t0, t1), u1 = PairSums(t2, t3);  // lanes 0-3: halves 0-3 of a0..a3; 4-7: halves 4-7
  return __builtin_shuffle(u0, u1, V8i{0, 1, 2, 3, 8, 9, 10, 11}) +
         __builtin_shuffle(u0, u1, V8i{4, 5, 6, 7, 12, 13, 14, 15});
}

// A surfel's gradient sums over one tile, per lane (added lane by lane once the surfel's rows are done).
struct GradAcc8 {
  V8f x0[2], minv[4], opacity, value0, value_uv[2], normal[3], feat[kSpecialisedChannels];
  GradAcc8() {
    const V8f z = Splat(0.0f);
    x0[0] = x0[1] = z;
    minv[0] = minv[1] = minv[2] = minv[3] = z;
    opacity = value0 = value_uv[0] = value_uv[1] = z;
    normal[0] = normal[1] = normal[2] = z;
    feat[0] = feat[1] = feat[2] = z;
  }
  // Adds the lanes' sums into pg and (the specialised channels) d_feat.
  void AddTo(ProjectedGrad<float>* pg, float* d_feat, int feat_channels) const {
    const V8f first[kLanes] = {x0[0], x0[1], minv[0], minv[1], minv[2], minv[3], opacity, value0};
    const V8f second[kLanes] = {value_uv[0], value_uv[1], normal[0], normal[1],
                                normal[2],   feat[0],     feat[1],   feat[2]};
    const V8f a = SumEach(first), b = SumEach(second);
    pg->x0[0] += a[0];
    pg->x0[1] += a[1];
    for (int k = 0; k < 4; ++k) pg->minv[k] += a[2 + k];
    pg->opacity += a[6];
    pg->value0 += a[7];
    pg->value_uv[0] += b[0];
    pg->value_uv[1] += b[1];
    for (int k = 0; k < 3; ++k) pg->normal[k] += b[2 + k];
    for (int c = 0; c < feat_channels; ++c) d_feat[c] += b[5 + c];
  }
};

// BackwardSpan on the lanes jlo..jhi of the 8 pixels [j0, j0 + 8) of a tile row (px0: the column of lane 0),
// operation for operation; the per-surfel sums go to the lanes of *ga (the generic channel count's feature
// gradients straight to d_feat).
template <int kC, bool kExtras>
__attribute__((noinline)) void BackwardGroup8(const ProjectedSurfel<float>& s, const float* f, int channels,
                                              int rank, float px0, float py, int j0, int jlo, int jhi,
                                              BackwardScratch<float>* sc, GradAcc8* ga, float* d_feat) {
  const int nc = FeatureCount<kC>(channels);
  PairEval8 e;
  EvalPair8(s, px0, py, &e);
  float* trans_p = sc->trans.data() + j0;
  float* acc_p = sc->acc.data() + j0;
  const V8f g_val = Load8(sc->g_val.data() + j0);
  const V8f g_alpha = Load8(sc->g_alpha.data() + j0);
  const V8i ncontrib = Load8(sc->ncontrib.data() + j0);
  const V8i valid = LaneMask(jlo, jhi) & (e.alpha > 0.0f) & (Splat(rank) < ncontrib);
  const V8f alpha = valid ? e.alpha : Splat(0.0f);
  const V8f inv_one_minus = 1.0f / (1.0f - alpha);
  const V8f t_before = Load8(trans_p) * inv_one_minus;
  const V8f w = alpha * t_before;
  V8f dot = g_alpha + g_val * e.value;
  V8f g_feat[kC > 0 ? kC : 1];
  if constexpr (kC > 0) {
    for (int c = 0; c < kC; ++c) {
      g_feat[c] = Load8(sc->g_feat.data() + c * kTilePixels + j0);
      dot += g_feat[c] * f[c];
    }
  } else if constexpr (kC == 0) {
    for (int c = 0; c < nc; ++c) dot += Load8(sc->g_feat.data() + c * kTilePixels + j0) * f[c];
  }
  V8f dl_dvalue = w * g_val;
  if constexpr (kExtras) {
    const V8f g_val2 = Load8(sc->g_val2.data() + j0);
    const V8f g_n0 = Load8(sc->g_nrm.data() + j0);
    const V8f g_n1 = Load8(sc->g_nrm.data() + kTilePixels + j0);
    const V8f g_n2 = Load8(sc->g_nrm.data() + 2 * kTilePixels + j0);
    const V8f g_med = Load8(sc->g_med.data() + j0);
    const V8i medrank = Load8(sc->medrank.data() + j0);
    dot += g_val2 * e.value * e.value + g_n0 * s.normal[0] + g_n1 * s.normal[1] + g_n2 * s.normal[2];
    dl_dvalue += 2.0f * w * g_val2 * e.value + ((valid & (Splat(rank) == medrank)) ? g_med : Splat(0.0f));
    ga->normal[0] += w * g_n0;
    ga->normal[1] += w * g_n1;
    ga->normal[2] += w * g_n2;
  }
  const V8f acc = Load8(acc_p);
  const V8f dl_dalpha = valid ? t_before * dot - acc * inv_one_minus : Splat(0.0f);
  Store8(acc_p, acc + w * dot);
  Store8(trans_p, t_before);
  if constexpr (kC > 0) {
    for (int c = 0; c < kC; ++c) ga->feat[c] += w * g_feat[c];
  }
  // BackwardPair, branch-free.
  const V8f live = e.clamped ? Splat(0.0f) : dl_dalpha;
  const V8f dl_drho = -0.5f * s.opacity * e.g * live;
  const V8f zero = Splat(0.0f);
  const V8f g_u = e.lowpass ? zero : 2.0f * e.u * dl_drho + dl_dvalue * s.value_uv[0];
  const V8f g_v = e.lowpass ? zero : 2.0f * e.v * dl_drho + dl_dvalue * s.value_uv[1];
  const V8f k_lp = e.lowpass ? static_cast<float>(2.0 / (kLowPassSigmaPx * kLowPassSigmaPx)) * dl_drho : zero;
  ga->opacity += live * e.g;
  ga->value0 += dl_dvalue;
  ga->value_uv[0] += e.lowpass ? zero : dl_dvalue * e.u;
  ga->value_uv[1] += e.lowpass ? zero : dl_dvalue * e.v;
  ga->minv[0] += g_u * e.dx;
  ga->minv[1] += g_u * e.dy;
  ga->minv[2] += g_v * e.dx;
  ga->minv[3] += g_v * e.dy;
  ga->x0[0] -= k_lp * e.dx + s.minv[0] * g_u + s.minv[2] * g_v;
  ga->x0[1] -= k_lp * e.dy + s.minv[1] * g_u + s.minv[3] * g_v;
  if constexpr (kC == 0) {
    // Generic channel count: the feature gradients lane by lane from the restored transmittances.
    for (int j = jlo; j <= jhi; ++j) {
      if (valid[j] == 0) continue;
      const float wj = e.alpha[j] * sc->trans[static_cast<std::size_t>(j0 + j)];
      for (int c = 0; c < nc; ++c)
        d_feat[c] += wj * sc->g_feat[static_cast<std::size_t>(c * kTilePixels + j0 + j)];
    }
  }
}
#undef SATSPLAT_VECTOR_INLINE
#endif  // SATSPLAT_KERNEL_VECTOR_SPANS

template <typename T, int kC, bool kExtras>
void BackwardAllTiles(const Surfels<T>& surfels, int width, int height, const RenderOptions& options,
                      const RenderState<T>& st, const OutputGrads<T>& og, T* records, unsigned char* record_used,
                      T* surfel_acc) {
  const int channels = surfels.channels();
  const int stride = kProjectedGradSize + channels;
  const int tiles = st.tiles_x * st.tiles_y;
  const bool has_feat = !og.features.empty(), has_nrm = !og.normal.empty(), has_med = !og.median.empty();
#pragma omp parallel if (tiles >= kMinParallelTiles)
  {
    BackwardScratch<T> sc;
#pragma omp for schedule(dynamic, 1)
    for (int tile = 0; tile < tiles; ++tile) {
      const int begin = st.tile_begin[tile], end = st.tile_begin[tile + 1];
      if (begin == end) continue;
      const TileBox box = MakeTileBox(tile, st.tiles_x, width, height);
      sc.Reset(channels);
      int last = 0;
      // Per tile row, the largest contributor count: a surfel at a rank >= it touches no pixel of that row.
      int row_last[kTileSize] = {};
      for (int row = box.r0; row < box.r1; ++row) {
        for (int col = box.c0; col < box.c1; ++col) {
          const int p = (row - box.r0) * kTileSize + (col - box.c0);
          const std::size_t gp = static_cast<std::size_t>(row) * width + col;
          sc.medrank[p] = st.median_rank[gp];
          const T t_final = st.final_transmittance[gp];
          sc.trans[p] = t_final;
          const T g_dist = PixelOr0(og.distortion, 0, row, col);
          T g_val = PixelOr0(og.depth, 0, row, col);
          T g_alpha = PixelOr0(og.alpha, 0, row, col);
          T g_val2 = T(0);
          if (g_dist != T(0)) {
            // distortion = 2 (W0 W2 - W1^2), W0 = 1 - T_final
            g_val += T(-4) * st.blended_depth[gp] * g_dist;
            g_val2 = T(2) * (T(1) - t_final) * g_dist;
            g_alpha += T(2) * st.blended_depth2[gp] * g_dist;
          }
          sc.g_val[p] = g_val;
          sc.g_val2[p] = g_val2;
          sc.g_alpha[p] = g_alpha;
          sc.g_med[p] = has_med ? og.median.at(0, row, col) : T(0);
          bool any = (g_val != T(0)) | (g_val2 != T(0)) | (g_alpha != T(0)) | (sc.g_med[p] != T(0));
          for (int c = 0; c < 3; ++c) {
            sc.g_nrm[c * kTilePixels + p] = has_nrm ? og.normal.at(c, row, col) : T(0);
            any |= sc.g_nrm[c * kTilePixels + p] != T(0);
          }
          for (int c = 0; c < channels; ++c) {
            sc.g_feat[c * kTilePixels + p] = has_feat ? og.features.at(c, row, col) : T(0);
            any |= sc.g_feat[c * kTilePixels + p] != T(0);
          }
          // A pixel without any output gradient adds exactly 0 to every surfel's gradient (dot = 0, so
          // dL/dalpha = 0 and the accumulated colour behind stays 0): it counts as having no contributor, and
          // rows and tiles of such pixels are skipped (the sun view's gradient lives on the shadowed pixels only).
          const int contrib = any ? st.n_contrib[gp] : 0;
          sc.ncontrib[p] = contrib;
          last = std::max(last, contrib);
          row_last[row - box.r0] = std::max(row_last[row - box.r0], contrib);
        }
      }
      for (int k = begin + last - 1; k >= begin; --k) {
        const int i = st.entries[k];
        const ProjectedSurfel<T>& s = st.binned[k];
        const PixelRect r = ClipToBox(st.binned_rect[k], box);
        if (r.empty()) continue;
        const T* f = st.binned_features.data() + static_cast<std::ptrdiff_t>(k) * FeatureCount<kC>(channels);
        ProjectedGrad<T> pg;
        ZeroProjectedGrad(&pg);
        std::fill(sc.d_feat.begin(), sc.d_feat.end(), T(0));
        bool touched = false;
#if defined(SATSPLAT_KERNEL_VECTOR_SPANS)
        // The vector spans' lane sums (float only; nothing for the scalar double path).
        std::conditional_t<std::is_same_v<T, float>, GradAcc8, char> ga{};
#endif
        const RowSpanner spanner(s);
        const int rank = k - begin;
        for (int row = r.r0; row <= r.r1; ++row) {
          if (rank >= row_last[row - box.r0]) continue;
          int lo = r.c0, hi = r.c1;
          if (!spanner.Clip(row, &lo, &hi)) continue;
#if defined(SATSPLAT_KERNEL_VECTOR_SPANS)
          if constexpr (std::is_same_v<T, float>) {
            const int row_offset = (row - box.r0) * kTileSize;
            ForEachGroup(lo - box.c0, hi - box.c0, [&](int g0, int jlo, int jhi) {
              BackwardGroup8<kC, kExtras>(s, f, channels, rank, static_cast<float>(box.c0 + g0),
                                          static_cast<float>(row), row_offset + g0, jlo, jhi, &sc, &ga,
                                          sc.d_feat.data());
            });
          } else
#endif
          {
            BackwardSpan<T, kC, kExtras>(s, f, channels, k - begin, static_cast<T>(lo), static_cast<T>(row),
                                         (row - box.r0) * kTileSize + (lo - box.c0), hi - lo + 1, &sc, &pg,
                                         sc.d_feat.data());
          }
          touched = true;
        }
        if (!touched) continue;
#if defined(SATSPLAT_KERNEL_VECTOR_SPANS)
        if constexpr (std::is_same_v<T, float>) ga.AddTo(&pg, sc.d_feat.data(), kC > 0 ? kC : 0);
#endif
        const T* pgv = &pg.x0[0];
        if (options.deterministic) {
          T* rec = records + static_cast<std::size_t>(k) * stride;
          for (int c = 0; c < kProjectedGradSize; ++c) rec[c] = pgv[c];
          for (int c = 0; c < channels; ++c) rec[kProjectedGradSize + c] = sc.d_feat[c];
          record_used[k] = 1;
        } else {
          T* a = surfel_acc + static_cast<std::size_t>(i) * stride;
          for (int c = 0; c < kProjectedGradSize; ++c) {
#pragma omp atomic
            a[c] += pgv[c];
          }
          for (int c = 0; c < channels; ++c) {
#pragma omp atomic
            a[kProjectedGradSize + c] += sc.d_feat[c];
          }
        }
      }
    }
  }
}

// Entry points: the forward and backward tile loops for the channel count and outputs at hand.
template <typename T>
std::int64_t RunForward(const Surfels<T>& surfels, int width, int height, const RenderOptions& options,
                        RenderState<T>* st, RenderOutputs<T>* out) {
  const bool extras = options.normal || options.distortion || options.median;
  if (!options.features) {
    return extras ? ForwardAllTiles<T, kNoFeatures, true>(surfels, width, height, options, st, out)
                  : ForwardAllTiles<T, kNoFeatures, false>(surfels, width, height, options, st, out);
  }
  if (surfels.channels() == kSpecialisedChannels) {
    return extras ? ForwardAllTiles<T, kSpecialisedChannels, true>(surfels, width, height, options, st, out)
                  : ForwardAllTiles<T, kSpecialisedChannels, false>(surfels, width, height, options, st, out);
  }
  return extras ? ForwardAllTiles<T, 0, true>(surfels, width, height, options, st, out)
                : ForwardAllTiles<T, 0, false>(surfels, width, height, options, st, out);
}

template <typename T>
void RunBackward(const Surfels<T>& surfels, int width, int height, const RenderOptions& options,
                 const RenderState<T>& st, const OutputGrads<T>& og, T* records, unsigned char* record_used,
                 T* surfel_acc) {
  const bool extras = !og.normal.empty() || !og.distortion.empty() || !og.median.empty();
  if (og.features.empty()) {
    if (extras)
      BackwardAllTiles<T, kNoFeatures, true>(surfels, width, height, options, st, og, records, record_used,
                                             surfel_acc);
    else
      BackwardAllTiles<T, kNoFeatures, false>(surfels, width, height, options, st, og, records, record_used,
                                              surfel_acc);
  } else if (surfels.channels() == kSpecialisedChannels) {
    if (extras)
      BackwardAllTiles<T, kSpecialisedChannels, true>(surfels, width, height, options, st, og, records,
                                                      record_used, surfel_acc);
    else
      BackwardAllTiles<T, kSpecialisedChannels, false>(surfels, width, height, options, st, og, records,
                                                       record_used, surfel_acc);
  } else {
    if (extras)
      BackwardAllTiles<T, 0, true>(surfels, width, height, options, st, og, records, record_used, surfel_acc);
    else
      BackwardAllTiles<T, 0, false>(surfels, width, height, options, st, og, records, record_used, surfel_acc);
  }
}

}  // namespace SATSPLAT_KERNEL_NS
// NOLINTEND(build/include_order)
