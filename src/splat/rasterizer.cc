#include "splat/rasterizer.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numeric>
#include <stdexcept>
#include <string>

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
  st->entries.resize(static_cast<std::size_t>(st->tile_begin[tiles]));
  std::copy(st->tile_begin.begin(), st->tile_begin.end() - 1, count.begin());
  for (int i = 0; i < n; ++i) {
    const PixelRect& t = tile_rect[i];
    for (int ty = t.r0; ty <= t.r1; ++ty)
      for (int tx = t.c0; tx <= t.c1; ++tx) st->entries[count[ty * st->tiles_x + tx]++] = i;
  }
#pragma omp parallel for schedule(dynamic, 4) if (tiles >= kMinParallelTiles)
  for (int k = 0; k < tiles; ++k) {
    std::sort(st->entries.begin() + st->tile_begin[k], st->entries.begin() + st->tile_begin[k + 1],
              [&proj](int a, int b) {
                const T da = proj[a].sort_depth, db = proj[b].sort_depth;
                return da < db || (da == db && a < b);
              });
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

// Scratch of one tile's forward, one per thread.
template <typename T>
struct ForwardScratch {
  std::vector<T> trans, feat, val, val2, nrm, med;
  std::vector<int> ncontrib, medrank;
  std::vector<unsigned char> done;
  void Reset(int channels) {
    constexpr std::size_t kPx = kTileSize * kTileSize;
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

template <typename T>
void AllocateOutputs(const RenderOptions& o, int channels, int h, int w, RenderOutputs<T>* out) {
  if (o.features) out->features = Image<T>(channels, h, w);
  if (o.depth) out->depth = Image<T>(1, h, w);
  if (o.alpha) out->alpha = Image<T>(1, h, w);
  if (o.normal) out->normal = Image<T>(3, h, w);
  if (o.distortion) out->distortion = Image<T>(1, h, w);
  if (o.median) out->median = Image<T>(1, h, w);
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
  RenderState<T> local;
  RenderState<T>& st = state != nullptr ? *state : local;
  const int width = camera.width, height = camera.height, channels = surfels.channels();
  st.tiles_x = (width + kTileSize - 1) / kTileSize;
  st.tiles_y = (height + kTileSize - 1) / kTileSize;
  st.camera = MakePairCamera<T>(camera, options.depth_measure);
  ProjectAll(surfels, st.camera, &st.projected);
  BinSurfels(st.projected, width, height, &st);

  const std::size_t npix = static_cast<std::size_t>(width) * height;
  st.final_transmittance.assign(npix, T(1));
  st.n_contrib.assign(npix, 0);
  st.median_rank.assign(npix, -1);
  const bool need_val2 = options.distortion;
  const bool need_val = options.depth || options.distortion || options.median;
  if (need_val2) {
    st.blended_depth.assign(npix, T(0));
    st.blended_depth2.assign(npix, T(0));
  } else {
    st.blended_depth.clear();
    st.blended_depth2.clear();
  }
  RenderOutputs<T> out;
  AllocateOutputs(options, channels, height, width, &out);

  const int tiles = st.tiles_x * st.tiles_y;
  const T* features = surfels.features.data();
  std::int64_t pairs = 0;
#pragma omp parallel reduction(+ : pairs) if (tiles >= kMinParallelTiles)
  {
    ForwardScratch<T> sc;
#pragma omp for schedule(dynamic, 1)
    for (int tile = 0; tile < tiles; ++tile) {
      const TileBox box = MakeTileBox(tile, st.tiles_x, width, height);
      const int tw = box.tw(), npx = box.npx();
      sc.Reset(channels);
      int active = npx;
      const int begin = st.tile_begin[tile], end = st.tile_begin[tile + 1];
      for (int k = begin; k < end && active > 0; ++k) {
        const int i = st.entries[k];
        const ProjectedSurfel<T>& s = st.projected[i];
        const PixelRect r = SurfelRect(s, box.c0, box.c1 - 1, box.r0, box.r1 - 1);
        if (r.empty()) continue;
        const T* f = features + static_cast<std::ptrdiff_t>(i) * channels;
        const int rank = k - begin;
        for (int row = r.r0; row <= r.r1; ++row) {
          const T py = static_cast<T>(row);
          for (int col = r.c0; col <= r.c1; ++col) {
            const int p = (row - box.r0) * tw + (col - box.c0);
            if (sc.done[p]) continue;
            ++pairs;
            PairEval<T> e;
            if (!EvalPair(s, static_cast<T>(col), py, &e)) continue;
            const T t_before = sc.trans[p];
            const T t_after = t_before * (T(1) - e.alpha);
            if (t_after < T(kTransmittanceMin)) {
              sc.done[p] = 1;
              --active;
              continue;
            }
            const T w = e.alpha * t_before;
            if (options.features)
              for (int c = 0; c < channels; ++c) sc.feat[c * npx + p] += w * f[c];
            if (need_val) sc.val[p] += w * e.value;
            if (need_val2) sc.val2[p] += w * e.value * e.value;
            if (options.normal)
              for (int c = 0; c < 3; ++c) sc.nrm[c * npx + p] += w * s.normal[c];
            if (t_before > T(0.5)) {
              sc.med[p] = e.value;
              sc.medrank[p] = rank;
            }
            sc.trans[p] = t_after;
            sc.ncontrib[p] = rank + 1;
          }
        }
      }
      // Write the tile out.
      for (int p = 0; p < npx; ++p) {
        const int row = box.r0 + p / tw, col = box.c0 + p % tw;
        const std::size_t gp = static_cast<std::size_t>(row) * width + col;
        st.final_transmittance[gp] = sc.trans[p];
        st.n_contrib[gp] = sc.ncontrib[p];
        st.median_rank[gp] = sc.medrank[p];
        const T a = T(1) - sc.trans[p];
        if (need_val2) {
          st.blended_depth[gp] = sc.val[p];
          st.blended_depth2[gp] = sc.val2[p];
        }
        if (options.features)
          for (int c = 0; c < channels; ++c) out.features.at(c, row, col) = sc.feat[c * npx + p];
        if (options.depth) out.depth.at(0, row, col) = sc.val[p];
        if (options.alpha) out.alpha.at(0, row, col) = a;
        if (options.normal)
          for (int c = 0; c < 3; ++c) out.normal.at(c, row, col) = sc.nrm[c * npx + p];
        if (options.distortion) out.distortion.at(0, row, col) = T(2) * (a * sc.val2[p] - sc.val[p] * sc.val[p]);
        if (options.median) out.median.at(0, row, col) = sc.med[p];
      }
    }
  }
  st.pairs_evaluated = pairs;
  return out;
}

namespace {

// Scratch of one tile's backward, one per thread.
template <typename T>
struct BackwardScratch {
  std::vector<T> trans, acc, g_val, g_val2, g_alpha, g_med, g_nrm, g_feat, d_feat;
  void Reset(int channels) {
    constexpr std::size_t kPx = kTileSize * kTileSize;
    trans.assign(kPx, T(0));
    acc.assign(kPx, T(0));
    g_val.assign(kPx, T(0));
    g_val2.assign(kPx, T(0));
    g_alpha.assign(kPx, T(0));
    g_med.assign(kPx, T(0));
    g_nrm.assign(3 * kPx, T(0));
    g_feat.assign(kPx * static_cast<std::size_t>(channels), T(0));
    d_feat.assign(static_cast<std::size_t>(channels), T(0));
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
  const bool has_feat = !og.features.empty(), has_nrm = !og.normal.empty(), has_med = !og.median.empty();

  constexpr int kP = kProjectedGradSize;
  const int stride = kP + channels;
  const int tiles = st.tiles_x * st.tiles_y;
  const std::size_t n_entries = st.entries.size();
  // Deterministic: one record per (tile, surfel) entry, reduced in entry order. Otherwise: atomic adds.
  std::vector<T> records;
  std::vector<unsigned char> record_used;
  std::vector<T> surfel_acc(static_cast<std::size_t>(n) * stride, T(0));
  if (options.deterministic) {
    records.assign(n_entries * stride, T(0));
    record_used.assign(n_entries, 0);
  }
  const T* features = surfels.features.data();

#pragma omp parallel if (tiles >= kMinParallelTiles)
  {
    BackwardScratch<T> sc;
#pragma omp for schedule(dynamic, 1)
    for (int tile = 0; tile < tiles; ++tile) {
      const int begin = st.tile_begin[tile], end = st.tile_begin[tile + 1];
      if (begin == end) continue;
      const TileBox box = MakeTileBox(tile, st.tiles_x, width, height);
      const int tw = box.tw(), npx = box.npx();
      sc.Reset(channels);
      int last = 0;
      for (int p = 0; p < npx; ++p) {
        const int row = box.r0 + p / tw, col = box.c0 + p % tw;
        const std::size_t gp = static_cast<std::size_t>(row) * width + col;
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
        for (int c = 0; c < 3; ++c) sc.g_nrm[c * npx + p] = has_nrm ? og.normal.at(c, row, col) : T(0);
        for (int c = 0; c < channels; ++c)
          sc.g_feat[c * npx + p] = has_feat ? og.features.at(c, row, col) : T(0);
      }
      for (int k = begin + last - 1; k >= begin; --k) {
        const int i = st.entries[k];
        const int rank = k - begin;
        const ProjectedSurfel<T>& s = st.projected[i];
        const PixelRect r = SurfelRect(s, box.c0, box.c1 - 1, box.r0, box.r1 - 1);
        if (r.empty()) continue;
        const T* f = features + static_cast<std::ptrdiff_t>(i) * channels;
        ProjectedGrad<T> pg;
        ZeroProjectedGrad(&pg);
        std::fill(sc.d_feat.begin(), sc.d_feat.end(), T(0));
        bool touched = false;
        for (int row = r.r0; row <= r.r1; ++row) {
          const std::size_t grow = static_cast<std::size_t>(row) * width;
          for (int col = r.c0; col <= r.c1; ++col) {
            const std::size_t gp = grow + col;
            if (rank >= st.n_contrib[gp]) continue;
            PairEval<T> e;
            if (!EvalPair(s, static_cast<T>(col), static_cast<T>(row), &e)) continue;
            const int p = (row - box.r0) * tw + (col - box.c0);
            const T one_minus = T(1) - e.alpha;
            const T t_before = sc.trans[p] / one_minus;
            const T w = e.alpha * t_before;
            T dot = sc.g_alpha[p] + sc.g_val[p] * e.value + sc.g_val2[p] * e.value * e.value;
            for (int c = 0; c < 3; ++c) dot += sc.g_nrm[c * npx + p] * s.normal[c];
            for (int c = 0; c < channels; ++c) dot += sc.g_feat[c * npx + p] * f[c];
            const T dl_dalpha = t_before * dot - sc.acc[p] / one_minus;
            sc.acc[p] += w * dot;
            sc.trans[p] = t_before;
            T dl_dvalue = w * (sc.g_val[p] + T(2) * sc.g_val2[p] * e.value);
            if (rank == st.median_rank[gp]) dl_dvalue += sc.g_med[p];
            for (int c = 0; c < 3; ++c) pg.normal[c] += w * sc.g_nrm[c * npx + p];
            for (int c = 0; c < channels; ++c) sc.d_feat[c] += w * sc.g_feat[c * npx + p];
            BackwardPair(s, e, dl_dalpha, dl_dvalue, &pg);
            touched = true;
          }
        }
        if (!touched) continue;
        const T* pgv = &pg.x0[0];
        if (options.deterministic) {
          T* rec = records.data() + static_cast<std::size_t>(k) * stride;
          for (int c = 0; c < kP; ++c) rec[c] = pgv[c];
          for (int c = 0; c < channels; ++c) rec[kP + c] = sc.d_feat[c];
          record_used[k] = 1;
        } else {
          T* acc = surfel_acc.data() + static_cast<std::size_t>(i) * stride;
          for (int c = 0; c < kP; ++c) {
#pragma omp atomic
            acc[c] += pgv[c];
          }
          for (int c = 0; c < channels; ++c) {
#pragma omp atomic
            acc[kP + c] += sc.d_feat[c];
          }
        }
      }
    }
  }
  if (options.deterministic) {
    for (std::size_t k = 0; k < n_entries; ++k) {
      if (!record_used[k]) continue;
      const T* rec = records.data() + k * stride;
      T* acc = surfel_acc.data() + static_cast<std::size_t>(st.entries[k]) * stride;
      for (int c = 0; c < stride; ++c) acc[c] += rec[c];
    }
  }

  // Per-surfel backward of the projection.
  RenderGrads<T>& g = *grads;
  g.surfels.Resize(n, channels);
  g.surfels.SetZero();
  std::vector<unsigned char> visible(static_cast<std::size_t>(n), 0);
  for (std::size_t k = 0; k < n_entries; ++k) visible[st.entries[k]] = 1;
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
  for (int i = 0; i < n; ++i) {
    if (!visible[i]) continue;
    const T* acc = surfel_acc.data() + static_cast<std::size_t>(i) * stride;
    ProjectedGrad<T> pg;
    std::copy(acc, acc + kP, &pg.x0[0]);
    T g_b[2] = {T(0), T(0)};
    BackwardProjectSurfel(surfels.means_in_tile.data() + 3 * i, surfels.quats.data() + 4 * i,
                          surfels.log_scales.data() + 2 * i, surfels.opacity_logits[i], st.camera, pg,
                          g.surfels.means_in_tile.data() + 3 * i, g.surfels.quats.data() + 4 * i,
                          g.surfels.log_scales.data() + 2 * i, &g.surfels.opacity_logits[i], g_b);
    for (int c = 0; c < channels; ++c) g.surfels.features(i, c) = acc[kP + c];
  }
  // dL/db = sum of dL/dx0 over surfels, in index order.
  g.b.setZero();
  for (int i = 0; i < n; ++i) {
    const T* acc = surfel_acc.data() + static_cast<std::size_t>(i) * stride;
    g.b[0] += static_cast<double>(acc[0]);
    g.b[1] += static_cast<double>(acc[1]);
    if (stats != nullptr && visible[i]) {
      stats->grad2d_norm_sum[i] += std::hypot(static_cast<double>(acc[0]), static_cast<double>(acc[1]));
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
