#include "splat/rasterizer.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <memory>
#include <numeric>
#include <stdexcept>
#include <string>
#include <utility>

namespace satsplat::splat {

namespace {

// Extra pixels around a surfel's AABB when binning and clipping, so that float rounding of the AABB never drops
// a pair with alpha >= kAlphaMin (cost: a few more rejected pairs).
constexpr double kBinMarginPx = 1.0;
// Below these sizes a loop runs on one thread: OpenMP's fork/join costs more than the work (small test images).
constexpr int kMinParallelSurfels = 2048;
constexpr int kMinParallelTiles = 8;

struct PixelRect {
  int c0 = 0, c1 = -1, r0 = 0, r1 = -1;  // inclusive
  bool empty() const { return c1 < c0 || r1 < r0; }
};

// Pixels of [col_lo, col_hi] x [row_lo, row_hi] that surfel s may touch with alpha >= kAlphaMin.
template <typename T>
PixelRect SurfelRect(const ProjectedSurfel<T>& s, int col_lo, int col_hi, int row_lo, int row_hi) {
  PixelRect r;
  if (!(s.rho_cut > T(0))) return r;
  const double hx = static_cast<double>(s.half_extent[0]) + kBinMarginPx;
  const double hy = static_cast<double>(s.half_extent[1]) + kBinMarginPx;
  const double x0 = static_cast<double>(s.x0[0]), y0 = static_cast<double>(s.x0[1]);
  const double lo_c = std::max(static_cast<double>(col_lo), std::ceil(x0 - hx));
  const double hi_c = std::min(static_cast<double>(col_hi), std::floor(x0 + hx));
  const double lo_r = std::max(static_cast<double>(row_lo), std::ceil(y0 - hy));
  const double hi_r = std::min(static_cast<double>(row_hi), std::floor(y0 + hy));
  if (!(lo_c <= hi_c) || !(lo_r <= hi_r)) return r;
  r.c0 = static_cast<int>(lo_c);
  r.c1 = static_cast<int>(hi_c);
  r.r0 = static_cast<int>(lo_r);
  r.r1 = static_cast<int>(hi_r);
  return r;
}

// Per-row column span of the pixels where alpha >= kAlphaMin is possible: the union (hull) of the ellipse
// u^2 + v^2 <= rho_cut and of the low-pass disc |x - x0|^2 <= sigma^2 rho_cut on that row. Evaluating only
// these pixels visits about pi/4 of the AABB for a round footprint and much less for a slanted thin one; it
// never drops a pair that EvalPair would keep (kSpanMarginPx covers rounding).
constexpr double kSpanMarginPx = 0.05;

struct RowSpanner {
  double x0, y0, a, b_per_dy, c_per_dy2, rho_cut, disc_r2;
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
        const double e_lo = x0 + (-b - r) / a, e_hi = x0 + (-b + r) / a;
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

template <typename T>
void CheckInputs(const Surfels<T>& surfels, const AffineCamera& camera) {
  surfels.Check();
  camera.Check();
}

template <typename T>
void ProjectAll(const Surfels<T>& surfels, const PairCamera<T>& pc, std::vector<ProjectedSurfel<T>>* out) {
  const int n = surfels.size();
  out->resize(static_cast<std::size_t>(n));
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
  for (int i = 0; i < n; ++i) {
    ProjectSurfel(surfels.means_in_tile.data() + 3 * i, surfels.quats.data() + 4 * i,
                  surfels.log_scales.data() + 2 * i, surfels.opacity_logits[i], pc, &(*out)[i],
                  static_cast<SurfelFrame<T>*>(nullptr));
  }
}

// Counting sort of (surfel, tile) pairs by tile, then a per-tile sort by (centre depth, index).
template <typename T>
void BinSurfels(const std::vector<ProjectedSurfel<T>>& proj, int width, int height, RenderState<T>* st) {
  const int n = static_cast<int>(proj.size());
  const int tiles = st->tiles_x * st->tiles_y;
  std::vector<PixelRect> tile_rect(static_cast<std::size_t>(n));
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
  for (int i = 0; i < n; ++i) {
    const PixelRect r = SurfelRect(proj[i], 0, width - 1, 0, height - 1);
    PixelRect t;
    if (!r.empty()) {
      t.c0 = r.c0 / kTileSize;
      t.c1 = r.c1 / kTileSize;
      t.r0 = r.r0 / kTileSize;
      t.r1 = r.r1 / kTileSize;
    }
    tile_rect[i] = t;
  }
  std::vector<int> count(static_cast<std::size_t>(tiles) + 1, 0);
  for (int i = 0; i < n; ++i) {
    const PixelRect& t = tile_rect[i];
    for (int ty = t.r0; ty <= t.r1; ++ty)
      for (int tx = t.c0; tx <= t.c1; ++tx) ++count[ty * st->tiles_x + tx];
  }
  st->tile_begin.assign(static_cast<std::size_t>(tiles) + 1, 0);
  for (int k = 0; k < tiles; ++k) st->tile_begin[k + 1] = st->tile_begin[k] + count[k];
  // (centre depth, index) keys: sorting them gives the dense reference's order (depth, ties by index) without
  // touching the projected surfels again.
  std::vector<std::pair<T, int>> keys(static_cast<std::size_t>(st->tile_begin[tiles]));
  std::copy(st->tile_begin.begin(), st->tile_begin.end() - 1, count.begin());
  for (int i = 0; i < n; ++i) {
    const PixelRect& t = tile_rect[i];
    if (t.empty()) continue;
    const T depth = proj[i].sort_depth;
    for (int ty = t.r0; ty <= t.r1; ++ty)
      for (int tx = t.c0; tx <= t.c1; ++tx) keys[count[ty * st->tiles_x + tx]++] = {depth, i};
  }
  st->entries.resize(keys.size());
#pragma omp parallel for schedule(dynamic, 4) if (tiles >= kMinParallelTiles)
  for (int k = 0; k < tiles; ++k) {
    std::sort(keys.begin() + st->tile_begin[k], keys.begin() + st->tile_begin[k + 1]);
    for (int e = st->tile_begin[k]; e < st->tile_begin[k + 1]; ++e) st->entries[e] = keys[e].second;
  }
}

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

constexpr int kTilePixels = kTileSize * kTileSize;
// Feature channel counts with a compile-time specialised kernel (the albedo case); others use the generic one.
constexpr int kSpecialisedChannels = 3;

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
int ForwardSpan(const ProjectedSurfel<T>& surfel, const T* f, int channels, int rank, T px0, T py, int j0,
                int len, ForwardScratch<T>* sc) {
  const ProjectedSurfel<T>& s = surfel;
  const int nc = kC > 0 ? kC : channels;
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
    } else {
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

template <typename T>
void AllocateOutputs(const RenderOptions& o, int channels, int h, int w, RenderOutputs<T>* out) {
  if (o.features) out->features = Image<T>(channels, h, w);
  if (o.depth) out->depth = Image<T>(1, h, w);
  if (o.alpha) out->alpha = Image<T>(1, h, w);
  if (o.normal) out->normal = Image<T>(3, h, w);
  if (o.distortion) out->distortion = Image<T>(1, h, w);
  if (o.median) out->median = Image<T>(1, h, w);
}

template <typename T, int kC, bool kExtras>
std::int64_t ForwardTile(const Surfels<T>& surfels, int tile, int width, int height, const RenderOptions& options,
                         RenderState<T>* st, RenderOutputs<T>* out, ForwardScratch<T>* sc) {
  const int channels = surfels.channels();
  const TileBox box = MakeTileBox(tile, st->tiles_x, width, height);
  sc->Reset(channels);
  int active = box.npx();
  std::int64_t pairs = 0;
  const int begin = st->tile_begin[tile], end = st->tile_begin[tile + 1];
  for (int k = begin; k < end && active > 0; ++k) {
    const ProjectedSurfel<T>& s = st->binned[k];
    const PixelRect r = SurfelRect(s, box.c0, box.c1 - 1, box.r0, box.r1 - 1);
    if (r.empty()) continue;
    const T* f = st->binned_features.data() + static_cast<std::ptrdiff_t>(k) * channels;
    const RowSpanner spanner(s);
    for (int row = r.r0; row <= r.r1; ++row) {
      int lo = r.c0, hi = r.c1;
      if (!spanner.Clip(row, &lo, &hi)) continue;
      pairs += hi - lo + 1;
      active -= ForwardSpan<T, kC, kExtras>(s, f, channels, k - begin, static_cast<T>(lo), static_cast<T>(row),
                                            (row - box.r0) * kTileSize + (lo - box.c0), hi - lo + 1, sc);
    }
  }
  // Write the tile out (scratch rows have stride kTileSize).
  const bool need_val2 = options.distortion;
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
      if (options.distortion)
        out->distortion.at(0, row, col) = T(2) * (a * sc->val2[p] - sc->val[p] * sc->val[p]);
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

}  // namespace

template <typename T>
PairCamera<T> MakePairCamera(const AffineCamera& camera, DepthMeasure measure) {
  PairCamera<T> pc{};
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) pc.W[3 * r + c] = static_cast<T>(camera.W(r, c));
  pc.b[0] = static_cast<T>(camera.b[0]);
  pc.b[1] = static_cast<T>(camera.b[1]);
  const Eigen::Vector3d d = camera.ViewDirection();
  const Eigen::Vector3d axis = measure == DepthMeasure::kViewDepth ? d : Eigen::Vector3d::UnitZ();
  for (int k = 0; k < 3; ++k) {
    pc.view_dir[k] = static_cast<T>(d[k]);
    pc.value_axis[k] = static_cast<T>(axis[k]);
  }
  return pc;
}

void DensifyStats::Reset(int count) {
  grad2d_norm_sum.assign(static_cast<std::size_t>(count), 0.0);
  visible_count.assign(static_cast<std::size_t>(count), 0);
}

template <typename T>
RenderOutputs<T> Render(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                        RenderState<T>* state) {
  CheckInputs(surfels, camera);
  const double t_start = omp_get_wtime();
  RenderState<T> local;
  RenderState<T>& st = state != nullptr ? *state : local;
  const int width = camera.width, height = camera.height, channels = surfels.channels();
  st.tiles_x = (width + kTileSize - 1) / kTileSize;
  st.tiles_y = (height + kTileSize - 1) / kTileSize;
  st.camera = MakePairCamera<T>(camera, options.depth_measure);
  ProjectAll(surfels, st.camera, &st.projected);
  BinSurfels(st.projected, width, height, &st);
  // Gather the projected surfels and their features in entry order: the tile loops (forward and backward) then
  // read memory sequentially instead of jumping through the surfel arrays (a cache miss per entry otherwise).
  const std::size_t n_entries = st.entries.size();
  st.binned.resize(n_entries);
  st.binned_features.resize(n_entries * static_cast<std::size_t>(channels));
  {
    const std::int64_t ne = static_cast<std::int64_t>(n_entries);
#pragma omp parallel for schedule(static) if (ne >= kMinParallelSurfels)
    for (std::int64_t k = 0; k < ne; ++k) {
      const int i = st.entries[static_cast<std::size_t>(k)];
      st.binned[static_cast<std::size_t>(k)] = st.projected[static_cast<std::size_t>(i)];
      for (int c = 0; c < channels; ++c)
        st.binned_features[static_cast<std::size_t>(k) * channels + c] = surfels.features(i, c);
    }
  }
  const double t_binned = omp_get_wtime();
  st.setup_seconds = t_binned - t_start;

  const std::size_t npix = static_cast<std::size_t>(width) * height;
  st.final_transmittance.resize(npix);
  st.n_contrib.resize(npix);
  st.median_rank.resize(npix);
  if (options.distortion) {
    st.blended_depth.resize(npix);
    st.blended_depth2.resize(npix);
  } else {
    st.blended_depth.clear();
    st.blended_depth2.clear();
  }
  RenderOutputs<T> out;
  AllocateOutputs(options, channels, height, width, &out);
  const bool extras = options.normal || options.distortion || options.median;
  std::int64_t pairs = 0;
  if (channels == kSpecialisedChannels) {
    pairs = extras ? ForwardAllTiles<T, kSpecialisedChannels, true>(surfels, width, height, options, &st, &out)
                   : ForwardAllTiles<T, kSpecialisedChannels, false>(surfels, width, height, options, &st, &out);
  } else {
    pairs = extras ? ForwardAllTiles<T, 0, true>(surfels, width, height, options, &st, &out)
                   : ForwardAllTiles<T, 0, false>(surfels, width, height, options, &st, &out);
  }
  st.pairs_evaluated = pairs;
  st.raster_seconds = omp_get_wtime() - t_binned;
  return out;
}

namespace {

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

template <typename T>
void CheckGradShape(const Image<T>& g, int channels, int h, int w, const char* name) {
  if (g.empty()) return;
  if (g.channels != channels || g.height != h || g.width != w) {
    throw std::invalid_argument(std::string("splat::RenderBackward: gradient image '") + name + "' is " +
                                std::to_string(g.channels) + "x" + std::to_string(g.height) + "x" +
                                std::to_string(g.width) + ", expected " + std::to_string(channels) + "x" +
                                std::to_string(h) + "x" + std::to_string(w));
  }
}

// Back-to-front step of one surfel over the pixels [j0, j0 + len) of one tile row: recovers each pixel's
// transmittance before the surfel, accumulates the surfel's gradient (a reduction over the pixels, so it
// vectorises) into pg and d_feat.
template <typename T, int kC, bool kExtras>
void BackwardSpan(const ProjectedSurfel<T>& surfel, const T* f, int channels, int rank, T px0, T py, int j0,
                  int len, BackwardScratch<T>* sc, ProjectedGrad<T>* pg, T* d_feat) {
  const ProjectedSurfel<T>& s = surfel;
  const int nc = kC > 0 ? kC : channels;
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
  static_assert(kC == 0 || kC == 3, "the specialised backward kernel handles 3 channels");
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
    } else {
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
  } else {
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
      for (int row = box.r0; row < box.r1; ++row) {
        for (int col = box.c0; col < box.c1; ++col) {
          const int p = (row - box.r0) * kTileSize + (col - box.c0);
          const std::size_t gp = static_cast<std::size_t>(row) * width + col;
          sc.ncontrib[p] = st.n_contrib[gp];
          sc.medrank[p] = st.median_rank[gp];
          last = std::max(last, st.n_contrib[gp]);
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
          for (int c = 0; c < 3; ++c) sc.g_nrm[c * kTilePixels + p] = has_nrm ? og.normal.at(c, row, col) : T(0);
          for (int c = 0; c < channels; ++c)
            sc.g_feat[c * kTilePixels + p] = has_feat ? og.features.at(c, row, col) : T(0);
        }
      }
      for (int k = begin + last - 1; k >= begin; --k) {
        const int i = st.entries[k];
        const ProjectedSurfel<T>& s = st.binned[k];
        const PixelRect r = SurfelRect(s, box.c0, box.c1 - 1, box.r0, box.r1 - 1);
        if (r.empty()) continue;
        const T* f = st.binned_features.data() + static_cast<std::ptrdiff_t>(k) * channels;
        ProjectedGrad<T> pg;
        ZeroProjectedGrad(&pg);
        std::fill(sc.d_feat.begin(), sc.d_feat.end(), T(0));
        bool touched = false;
        const RowSpanner spanner(s);
        for (int row = r.r0; row <= r.r1; ++row) {
          int lo = r.c0, hi = r.c1;
          if (!spanner.Clip(row, &lo, &hi)) continue;
          BackwardSpan<T, kC, kExtras>(s, f, channels, k - begin, static_cast<T>(lo), static_cast<T>(row),
                                       (row - box.r0) * kTileSize + (lo - box.c0), hi - lo + 1, &sc, &pg,
                                       sc.d_feat.data());
          touched = true;
        }
        if (!touched) continue;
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

}  // namespace

template <typename T>
void RenderBackward(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                    const RenderState<T>& st, const OutputGrads<T>& og, RenderGrads<T>* grads,
                    DensifyStats* stats) {
  const int n = surfels.size(), channels = surfels.channels();
  const int width = camera.width, height = camera.height;
  if (static_cast<int>(st.projected.size()) != n) {
    throw std::invalid_argument("splat::RenderBackward: state does not belong to these surfels");
  }
  CheckGradShape(og.features, channels, height, width, "features");
  CheckGradShape(og.depth, 1, height, width, "depth");
  CheckGradShape(og.alpha, 1, height, width, "alpha");
  CheckGradShape(og.normal, 3, height, width, "normal");
  CheckGradShape(og.distortion, 1, height, width, "distortion");
  CheckGradShape(og.median, 1, height, width, "median");
  if (!og.distortion.empty() && st.blended_depth2.empty()) {
    throw std::invalid_argument("splat::RenderBackward: distortion gradient without a distortion forward");
  }
  if (stats != nullptr && (static_cast<int>(stats->grad2d_norm_sum.size()) != n ||
                           static_cast<int>(stats->visible_count.size()) != n)) {
    throw std::invalid_argument("splat::RenderBackward: DensifyStats not sized to the surfel count");
  }
  constexpr int kP = kProjectedGradSize;
  const int stride = kP + channels;
  const std::size_t n_entries = st.entries.size();
  // Deterministic: one record per (tile, surfel) entry, reduced per surfel in entry order. Otherwise: atomics.
  std::vector<T> surfel_acc(static_cast<std::size_t>(n) * stride, T(0));
  std::unique_ptr<T[]> records;
  std::vector<unsigned char> record_used;
  if (options.deterministic) {
    records.reset(new T[n_entries * stride]);  // written before read (record_used)
    record_used.assign(n_entries, 0);
  }
  const bool extras = !og.normal.empty() || !og.distortion.empty() || !og.median.empty();
  if (channels == kSpecialisedChannels) {
    if (extras)
      BackwardAllTiles<T, kSpecialisedChannels, true>(surfels, width, height, options, st, og, records.get(),
                                                      record_used.data(), surfel_acc.data());
    else
      BackwardAllTiles<T, kSpecialisedChannels, false>(surfels, width, height, options, st, og, records.get(),
                                                       record_used.data(), surfel_acc.data());
  } else {
    if (extras)
      BackwardAllTiles<T, 0, true>(surfels, width, height, options, st, og, records.get(), record_used.data(),
                                   surfel_acc.data());
    else
      BackwardAllTiles<T, 0, false>(surfels, width, height, options, st, og, records.get(), record_used.data(),
                                    surfel_acc.data());
  }
  // Entries of each surfel in entry order (a CSR), so that the deterministic reduction runs in parallel.
  std::vector<int> surfel_begin(static_cast<std::size_t>(n) + 1, 0);
  for (std::size_t k = 0; k < n_entries; ++k) ++surfel_begin[st.entries[k] + 1];
  for (int i = 0; i < n; ++i) surfel_begin[i + 1] += surfel_begin[i];
  if (options.deterministic) {
    std::vector<int> surfel_entries(n_entries);
    std::vector<int> fill(surfel_begin.begin(), surfel_begin.end() - 1);
    for (std::size_t k = 0; k < n_entries; ++k) surfel_entries[fill[st.entries[k]]++] = static_cast<int>(k);
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
    for (int i = 0; i < n; ++i) {
      T* a = surfel_acc.data() + static_cast<std::size_t>(i) * stride;
      for (int e = surfel_begin[i]; e < surfel_begin[i + 1]; ++e) {
        const std::size_t k = static_cast<std::size_t>(surfel_entries[e]);
        if (!record_used[k]) continue;
        const T* rec = records.get() + k * stride;
        for (int c = 0; c < stride; ++c) a[c] += rec[c];
      }
    }
  }

  // Per-surfel backward of the projection.
  RenderGrads<T>& g = *grads;
  g.surfels.Resize(n, channels);
  g.surfels.SetZero();
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
  for (int i = 0; i < n; ++i) {
    if (surfel_begin[i] == surfel_begin[i + 1]) continue;  // in no tile: invisible
    const T* a = surfel_acc.data() + static_cast<std::size_t>(i) * stride;
    ProjectedGrad<T> pg;
    std::copy(a, a + kP, &pg.x0[0]);
    T g_b[2] = {T(0), T(0)};
    BackwardProjectSurfel(surfels.means_in_tile.data() + 3 * i, surfels.quats.data() + 4 * i,
                          surfels.log_scales.data() + 2 * i, surfels.opacity_logits[i], st.camera, pg,
                          g.surfels.means_in_tile.data() + 3 * i, g.surfels.quats.data() + 4 * i,
                          g.surfels.log_scales.data() + 2 * i, &g.surfels.opacity_logits[i], g_b);
    for (int c = 0; c < channels; ++c) g.surfels.features(i, c) = a[kP + c];
  }
  // dL/db = sum of dL/dx0 over surfels, in index order.
  g.b.setZero();
  for (int i = 0; i < n; ++i) {
    const T* a = surfel_acc.data() + static_cast<std::size_t>(i) * stride;
    g.b[0] += static_cast<double>(a[0]);
    g.b[1] += static_cast<double>(a[1]);
    if (stats != nullptr && surfel_begin[i] != surfel_begin[i + 1]) {
      stats->grad2d_norm_sum[i] += std::hypot(static_cast<double>(a[0]), static_cast<double>(a[1]));
      stats->visible_count[i] += 1;
    }
  }
}

RenderOutputs<double> RenderDense(const Surfels<double>& surfels, const AffineCamera& camera,
                                  const RenderOptions& options) {
  CheckInputs(surfels, camera);
  const int n = surfels.size(), channels = surfels.channels();
  const int width = camera.width, height = camera.height;
  const PairCamera<double> pc = MakePairCamera<double>(camera, options.depth_measure);
  std::vector<ProjectedSurfel<double>> proj;
  ProjectAll(surfels, pc, &proj);
  std::vector<int> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&proj](int a, int b) {
    return proj[a].sort_depth < proj[b].sort_depth || (proj[a].sort_depth == proj[b].sort_depth && a < b);
  });
  RenderOutputs<double> out;
  AllocateOutputs(options, channels, height, width, &out);
#pragma omp parallel for schedule(dynamic, 1)
  for (int row = 0; row < height; ++row) {
    std::vector<double> f_sum(static_cast<std::size_t>(channels));
    for (int col = 0; col < width; ++col) {
      std::fill(f_sum.begin(), f_sum.end(), 0.0);
      double trans = 1.0, w0 = 0.0, w1 = 0.0, w2 = 0.0, median = 0.0;
      double nrm[3] = {0.0, 0.0, 0.0};
      for (int i : order) {
        PairEval<double> e;
        if (!EvalPair(proj[i], static_cast<double>(col), static_cast<double>(row), &e)) continue;
        const double t_after = trans * (1.0 - e.alpha);
        if (t_after < kTransmittanceMin) break;
        const double w = e.alpha * trans;
        for (int c = 0; c < channels; ++c) f_sum[c] += w * surfels.features(i, c);
        w0 += w;
        w1 += w * e.value;
        w2 += w * e.value * e.value;
        for (int c = 0; c < 3; ++c) nrm[c] += w * proj[i].normal[c];
        if (trans > 0.5) median = e.value;
        trans = t_after;
      }
      if (options.features)
        for (int c = 0; c < channels; ++c) out.features.at(c, row, col) = f_sum[c];
      if (options.depth) out.depth.at(0, row, col) = w1;
      if (options.alpha) out.alpha.at(0, row, col) = 1.0 - trans;
      if (options.normal)
        for (int c = 0; c < 3; ++c) out.normal.at(c, row, col) = nrm[c];
      if (options.distortion) out.distortion.at(0, row, col) = 2.0 * (w0 * w2 - w1 * w1);
      if (options.median) out.median.at(0, row, col) = median;
    }
  }
  return out;
}

template PairCamera<float> MakePairCamera<float>(const AffineCamera&, DepthMeasure);
template PairCamera<double> MakePairCamera<double>(const AffineCamera&, DepthMeasure);
template RenderOutputs<float> Render<float>(const Surfels<float>&, const AffineCamera&, const RenderOptions&,
                                            RenderState<float>*);
template RenderOutputs<double> Render<double>(const Surfels<double>&, const AffineCamera&, const RenderOptions&,
                                              RenderState<double>*);
template void RenderBackward<float>(const Surfels<float>&, const AffineCamera&, const RenderOptions&,
                                    const RenderState<float>&, const OutputGrads<float>&, RenderGrads<float>*,
                                    DensifyStats*);
template void RenderBackward<double>(const Surfels<double>&, const AffineCamera&, const RenderOptions&,
                                     const RenderState<double>&, const OutputGrads<double>&, RenderGrads<double>*,
                                     DensifyStats*);

}  // namespace satsplat::splat
