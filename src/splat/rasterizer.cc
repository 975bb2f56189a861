#include "splat/rasterizer.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <memory>
#include <numeric>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>

#include "splat/backend.h"
#include "splat/raster_host.h"

namespace satsplat::splat {

namespace {

// Below these sizes a loop runs on one thread: OpenMP's fork/join costs more than the work (small test images).
constexpr int kMinParallelSurfels = 2048;
constexpr int kMinParallelTiles = 8;
using raster_host::kSumBlock;

// Pixels of [col_lo, col_hi] x [row_lo, row_hi] that surfel s may touch with alpha >= kAlphaMin
// (pair_math.h's SurfelPixelBounds, which the CUDA backend bins with too).
template <typename T>
PixelRect SurfelRect(const ProjectedSurfel<T>& s, int col_lo, int col_hi, int row_lo, int row_hi) {
  PixelRect r;  // empty unless SurfelPixelBounds writes it
  SurfelPixelBounds(s, col_lo, col_hi, row_lo, row_hi, &r.c0, &r.c1, &r.r0, &r.r1);
  return r;
}

template <typename T>
void CheckInputs(const Surfels<T>& surfels, const AffineCamera& camera) {
  surfels.Check();
  camera.Check();
}

// Upper bound of r = sqrt(rho_cut) = sqrt(2 ln(255 o)) for any opacity o < 1 (ProjectSurfel's cut radius).
constexpr double kMaxCutRadius = 3.3290;  // sqrt(2 ln 255) = 3.32887...
// The smallest reach ProjectAll's cull gives a surfel (its low-pass disc, the binning margin and a pixel).
constexpr double kMinReachPx = kMaxCutRadius * kLowPassSigmaPx + kBinMarginPx + 1.0;

// Projects every surfel; with cull_width/cull_height > 0 (the tiled renderer), surfels that cannot reach the
// image of that size are marked invisible without their projection. The dense reference projects all.
template <typename T>
void ProjectAll(const Surfels<T>& surfels, const PairCamera<T>& pc, int cull_width, int cull_height,
                StateVector<ProjectedSurfel<T>>* out) {
  const int n = surfels.size();
  out->resize(static_cast<std::size_t>(n));
  // A surfel whose centre is farther outside the image than any footprint it can have is invisible without
  // its projection: its half extent is at most r * (largest scale * |W|_F) or the low-pass disc r * sigma
  // (the footprint's axes are W t_u s_u and W t_v s_v with t_u, t_v orthonormal), plus the binning margin and
  // a pixel for rounding. Views that see a small part of the tile (the multi-scale refinement's) skip most.
  double wf2 = 0.0;
  for (int k = 0; k < 6; ++k) wf2 += static_cast<double>(pc.W[k]) * static_cast<double>(pc.W[k]);
  const double w_frobenius = std::sqrt(wf2);
  const T* W = pc.W;
  const bool cull = cull_width > 0 && cull_height > 0;
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
  for (int i = 0; i < n; ++i) {
    const T* mean = surfels.means_in_tile.data() + 3 * i;
    const T x = W[0] * mean[0] + W[1] * mean[1] + W[2] * mean[2] + pc.b[0];
    const T y = W[3] * mean[0] + W[4] * mean[1] + W[5] * mean[2] + pc.b[1];
    const double xd = static_cast<double>(x), yd = static_cast<double>(y);
    // How far the centre lies outside the image; the footprint's reach (an exp) only where it is farther than
    // the smallest reach any surfel has (most surfels of a view lie inside it).
    const double outside = std::max(std::max(-xd, xd - (cull_width - 1)), std::max(-yd, yd - (cull_height - 1)));
    bool culled = false;
    if (cull && outside > kMinReachPx) {
      const double smax = std::exp(
          static_cast<double>(std::max(surfels.log_scales.data()[2 * i], surfels.log_scales.data()[2 * i + 1])));
      culled = outside > kMaxCutRadius * std::max(smax * w_frobenius, kLowPassSigmaPx) + kBinMarginPx + 1.0;
    }
    if (culled) {
      ProjectedSurfel<T>& o = (*out)[static_cast<std::size_t>(i)];
      o = ProjectedSurfel<T>{};
      o.x0[0] = x;
      o.x0[1] = y;
      o.rho_cut = T(-1);  // invisible (SurfelRect: empty)
      continue;
    }
    ProjectSurfel(mean, surfels.quats.data() + 4 * i, surfels.log_scales.data() + 2 * i, surfels.opacity_logits[i],
                  pc, &(*out)[static_cast<std::size_t>(i)], static_cast<SurfelFrame<T>*>(nullptr));
  }
}

// Bits per digit of DepthOrder's radix sort: 2^11 counters (8 KB) stay in the L1 cache, where 16-bit digits'
// 512 KB histograms did not (three passes for float keys instead of two, each cheaper).
constexpr int kDepthRadixBits = 11;

// Indices of the surfels with a non-empty rect in (centre depth, index) order: a stable LSD radix sort of the
// depths' ordered bits in kDepthRadixBits digits, starting from index order (so ties keep index order), every
// digit's histogram from one read of the keys; passes where every key has the same digit are skipped.
template <typename T>
std::vector<int> DepthOrder(const StateVector<ProjectedSurfel<T>>& proj, const std::vector<PixelRect>& tile_rect) {
  using U = decltype(OrderedBits(T(0)));
  constexpr int kKeyBits = static_cast<int>(8 * sizeof(U));
  constexpr int kPasses = (kKeyBits + kDepthRadixBits - 1) / kDepthRadixBits;
  constexpr std::size_t kBuckets = std::size_t(1) << kDepthRadixBits;
  constexpr U kDigitMask = static_cast<U>(kBuckets - 1);
  std::vector<int> order, next;
  std::vector<U> keys, next_keys;
  order.reserve(proj.size());
  keys.reserve(proj.size());
  for (std::size_t i = 0; i < proj.size(); ++i) {
    if (tile_rect[i].empty()) continue;
    order.push_back(static_cast<int>(i));
    keys.push_back(OrderedBits(proj[i].sort_depth));
  }
  next.resize(order.size());
  next_keys.resize(order.size());
  // Counts fit 32 bits: there are fewer keys than surfels, an int.
  std::vector<std::uint32_t> histograms(kPasses * kBuckets, 0);
  for (const U k : keys) {
    for (int p = 0; p < kPasses; ++p) ++histograms[p * kBuckets + ((k >> (p * kDepthRadixBits)) & kDigitMask)];
  }
  for (int p = 0; p < kPasses; ++p) {
    std::uint32_t* count = histograms.data() + p * kBuckets;
    if (std::find(count, count + kBuckets, static_cast<std::uint32_t>(keys.size())) != count + kBuckets) continue;
    std::uint32_t start = 0;  // exclusive prefix sums: each digit's first slot
    for (std::size_t b = 0; b < kBuckets; ++b) {
      const std::uint32_t c = count[b];
      count[b] = start;
      start += c;
    }
    const int shift = p * kDepthRadixBits;
    for (std::size_t j = 0; j < keys.size(); ++j) {
      const std::uint32_t to = count[(keys[j] >> shift) & kDigitMask]++;
      next[to] = order[j];
      next_keys[to] = keys[j];
    }
    order.swap(next);
    keys.swap(next_keys);
  }
  return order;
}

// Binning: each surfel's tile rect, then a counting sort of the (surfel, tile) pairs by tile that visits the
// surfels in (centre depth, index) order, so that each tile's list comes out depth-sorted (the dense
// reference's order: depth, ties by index) without a sort per tile. The same pass records each surfel's entries
// (a CSR, in ascending entry order) for the backward's per-surfel reduction. Then the projected surfels (and
// their features when `gather_features`) are gathered in entry order: the tile loops (forward and backward) then
// read memory sequentially instead of jumping through the surfel arrays (a cache miss per entry otherwise).
template <typename T>
void BinSurfels(const Surfels<T>& surfels, const StateVector<ProjectedSurfel<T>>& proj, int width, int height,
                bool gather_features, RenderState<T>* st) {
  const int n = static_cast<int>(proj.size());
  const int tiles = st->tiles_x * st->tiles_y;
  std::vector<PixelRect> pixel_rect(static_cast<std::size_t>(n)), tile_rect(static_cast<std::size_t>(n));
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
  for (int i = 0; i < n; ++i) {
    const PixelRect r = SurfelRect(proj[i], 0, width - 1, 0, height - 1);
    pixel_rect[i] = r;
    PixelRect t;
    if (!r.empty()) {
      t.c0 = r.c0 / kTileSize;
      t.c1 = r.c1 / kTileSize;
      t.r0 = r.r0 / kTileSize;
      t.r1 = r.r1 / kTileSize;
    }
    tile_rect[i] = t;
  }
  st->surfel_entry_begin.assign(static_cast<std::size_t>(n) + 1, 0);
  for (int i = 0; i < n; ++i) {
    const PixelRect& t = tile_rect[i];
    const int area = t.empty() ? 0 : (t.c1 - t.c0 + 1) * (t.r1 - t.r0 + 1);
    st->surfel_entry_begin[i + 1] = st->surfel_entry_begin[i] + area;
  }
  // The depth order in `chunks` consecutive pieces, one a thread: counts per (chunk, tile), then each chunk's
  // start in each tile (the tile's start plus the earlier chunks' counts), then each chunk scatters its surfels in
  // order. A tile's list is the chunks' pieces in chunk order, so the result is the serial one on any thread
  // count.
  const std::vector<int> order = DepthOrder(proj, tile_rect);
  const int m = static_cast<int>(order.size());
  const int chunks = m >= kMinParallelSurfels ? std::max(1, omp_get_max_threads()) : 1;
  const std::size_t stride = static_cast<std::size_t>(tiles);
  std::vector<int> chunk_count(static_cast<std::size_t>(chunks) * stride, 0);
  const auto chunk_range = [m, chunks](int c) {
    return std::pair<int, int>(static_cast<int>(static_cast<std::int64_t>(m) * c / chunks),
                               static_cast<int>(static_cast<std::int64_t>(m) * (c + 1) / chunks));
  };
#pragma omp parallel for schedule(static, 1) if (chunks > 1)
  for (int c = 0; c < chunks; ++c) {
    int* cnt = chunk_count.data() + static_cast<std::size_t>(c) * stride;
    const auto [o0, o1] = chunk_range(c);
    for (int o = o0; o < o1; ++o) {
      const PixelRect& t = tile_rect[static_cast<std::size_t>(order[static_cast<std::size_t>(o)])];
      for (int ty = t.r0; ty <= t.r1; ++ty)
        for (int tx = t.c0; tx <= t.c1; ++tx) ++cnt[ty * st->tiles_x + tx];
    }
  }
  st->tile_begin.assign(static_cast<std::size_t>(tiles) + 1, 0);
  for (int k = 0; k < tiles; ++k) {
    int total = 0;
    for (int c = 0; c < chunks; ++c) {
      int& cnt = chunk_count[static_cast<std::size_t>(c) * stride + static_cast<std::size_t>(k)];
      const int here = cnt;
      cnt = st->tile_begin[k] + total;  // this chunk's next entry in tile k
      total += here;
    }
    st->tile_begin[k + 1] = st->tile_begin[k] + total;
  }
  const std::size_t n_entries = static_cast<std::size_t>(st->tile_begin[tiles]);
  st->entries.resize(n_entries);
  st->surfel_entries.resize(n_entries);
#pragma omp parallel for schedule(static, 1) if (chunks > 1)
  for (int c = 0; c < chunks; ++c) {
    int* next = chunk_count.data() + static_cast<std::size_t>(c) * stride;
    const auto [o0, o1] = chunk_range(c);
    for (int o = o0; o < o1; ++o) {
      const int i = order[static_cast<std::size_t>(o)];
      const PixelRect& t = tile_rect[static_cast<std::size_t>(i)];
      int j = st->surfel_entry_begin[i];
      // Rows of tiles, then columns: ascending tile index, hence ascending entry index k.
      for (int ty = t.r0; ty <= t.r1; ++ty) {
        for (int tx = t.c0; tx <= t.c1; ++tx) {
          const int k = next[ty * st->tiles_x + tx]++;
          st->entries[k] = i;
          st->surfel_entries[j++] = k;
        }
      }
    }
  }
  const int channels = gather_features ? surfels.channels() : 0;
  st->binned.resize(n_entries);
  st->binned_rect.resize(n_entries);
  st->binned_features.resize(n_entries * static_cast<std::size_t>(channels));
  const std::int64_t ne = static_cast<std::int64_t>(n_entries);
#pragma omp parallel for schedule(static) if (ne >= kMinParallelSurfels)
  for (std::int64_t k = 0; k < ne; ++k) {
    const int i = st->entries[static_cast<std::size_t>(k)];
    st->binned[static_cast<std::size_t>(k)] = proj[static_cast<std::size_t>(i)];
    st->binned_rect[static_cast<std::size_t>(k)] = pixel_rect[static_cast<std::size_t>(i)];
    for (int c = 0; c < channels; ++c)
      st->binned_features[static_cast<std::size_t>(k) * channels + c] = surfels.features(i, c);
  }
}

using raster_host::AllocateOutputs;

// The tile kernels, twice: baseline x86-64 (SSE2, scalar span loops: the reference) and AVX2 + FMA (explicit
// 8-lane float spans), chosen at run time (raster_kernels.inc).
#define SATSPLAT_KERNEL_NS kernels_baseline
#include "splat/raster_kernels.inc"
#undef SATSPLAT_KERNEL_NS
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define SATSPLAT_HAVE_AVX2_KERNELS 1
#pragma GCC push_options
#pragma GCC target("avx2,fma")
#define SATSPLAT_KERNEL_NS kernels_avx2
#define SATSPLAT_KERNEL_VECTOR_SPANS 1
#include "splat/raster_kernels.inc"
#undef SATSPLAT_KERNEL_VECTOR_SPANS
#undef SATSPLAT_KERNEL_NS
#pragma GCC pop_options
#endif

template <typename T>
std::int64_t RunForwardAvx2(const Surfels<T>& surfels, int width, int height, const RenderOptions& options,
                            RenderState<T>* st, RenderOutputs<T>* out) {
#if defined(SATSPLAT_HAVE_AVX2_KERNELS)
  return kernels_avx2::RunForward(surfels, width, height, options, st, out);
#else
  return kernels_baseline::RunForward(surfels, width, height, options, st, out);
#endif
}

template <typename T>
void RunBackwardAvx2(const Surfels<T>& surfels, int width, int height, const RenderOptions& options,
                     const RenderState<T>& st, const OutputGrads<T>& og, T* records, unsigned char* record_used,
                     T* surfel_acc) {
#if defined(SATSPLAT_HAVE_AVX2_KERNELS)
  kernels_avx2::RunBackward(surfels, width, height, options, st, og, records, record_used, surfel_acc);
#else
  kernels_baseline::RunBackward(surfels, width, height, options, st, og, records, record_used, surfel_acc);
#endif
}

// True when this CPU runs the AVX2 + FMA kernels (checked once).
bool UseAvx2Kernels(const RenderOptions& options) {
#if defined(SATSPLAT_HAVE_AVX2_KERNELS)
  static const bool cpu_has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return cpu_has && options.kernels == RenderOptions::Kernels::kAuto;
#else
  (void)options;
  return false;
#endif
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
RenderOutputs<T> RenderCpu(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                           RenderState<T>* state) {
  CheckInputs(surfels, camera);
  const double t_start = omp_get_wtime();
  RenderState<T> local;
  RenderState<T>& st = state != nullptr ? *state : local;
  st.backend = nullptr;
  st.device.reset();
  const int width = camera.width, height = camera.height, channels = surfels.channels();
  st.tiles_x = (width + kTileSize - 1) / kTileSize;
  st.tiles_y = (height + kTileSize - 1) / kTileSize;
  st.camera = MakePairCamera<T>(camera, options.depth_measure);
  ProjectAll(surfels, st.camera, width, height, &st.projected);
  // Features are gathered only for a render that blends them (a backward with feature gradients needs them).
  BinSurfels(surfels, st.projected, width, height, options.features, &st);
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
  const std::int64_t pairs = UseAvx2Kernels(options)
                                 ? RunForwardAvx2(surfels, width, height, options, &st, &out)
                                 : kernels_baseline::RunForward(surfels, width, height, options, &st, &out);
  st.pairs_evaluated = pairs;
  st.raster_seconds = omp_get_wtime() - t_binned;
  return out;
}

template <typename T>
void RenderBackward(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                    const RenderState<T>& st, const OutputGrads<T>& og, RenderGrads<T>* grads,
                    DensifyStats* stats) {
  grads->surfels.Resize(surfels.size(), surfels.channels());
  grads->surfels.SetZero();
  grads->b.setZero();
  RenderBackwardAdd(surfels, camera, options, st, og, &grads->surfels, &grads->b, stats);
}

template <typename T>
RenderOutputs<T> Render(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                        RenderState<T>* state) {
  if (options.backend == nullptr) return RenderCpu(surfels, camera, options, state);
  if constexpr (std::is_same_v<T, float>) {
    RenderState<T> local;
    RenderState<T>& st = state != nullptr ? *state : local;
    RenderOutputs<T> out = options.backend->Render(surfels, camera, options, &st);
    st.backend = options.backend;
    return out;
  } else {
    throw std::invalid_argument("splat::Render: a backend renders float surfels (double is the CPU reference's)");
  }
}

template <typename T>
void RenderBackwardAdd(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                       const RenderState<T>& st, const OutputGrads<T>& og, Surfels<T>* grad_surfels,
                       Eigen::Vector2d* grad_b, DensifyStats* stats) {
  if (st.backend != options.backend) {
    throw std::invalid_argument("splat::RenderBackward: the state was rendered by another backend (" +
                                std::string(st.backend != nullptr ? st.backend->name() : "the CPU functions") +
                                ")");
  }
  if (options.backend == nullptr) {
    RenderBackwardAddCpu(surfels, camera, options, st, og, grad_surfels, grad_b, stats);
    return;
  }
  if constexpr (std::is_same_v<T, float>) {
    options.backend->BackwardAdd(surfels, camera, options, st, og, grad_surfels, grad_b, stats);
  } else {
    throw std::invalid_argument("splat::RenderBackward: a backend renders float surfels");
  }
}

template <typename T>
void RenderBackwardAddCpu(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                          const RenderState<T>& st, const OutputGrads<T>& og, Surfels<T>* grad_surfels,
                          Eigen::Vector2d* grad_b, DensifyStats* stats) {
  const int n = surfels.size(), channels = surfels.channels();
  const int width = camera.width, height = camera.height;
  if (static_cast<int>(st.projected.size()) != n) {
    throw std::invalid_argument("splat::RenderBackward: state does not belong to these surfels");
  }
  raster_host::CheckGradTarget(*grad_surfels, n, channels, "splat::RenderBackward");
  raster_host::CheckOutputGrads(og, channels, height, width, "splat::RenderBackward");
  if (!og.distortion.empty() && st.blended_depth2.empty()) {
    throw std::invalid_argument("splat::RenderBackward: distortion gradient without a distortion forward");
  }
  if (!og.features.empty() &&
      st.binned_features.size() != st.entries.size() * static_cast<std::size_t>(channels)) {
    throw std::invalid_argument("splat::RenderBackward: feature gradient without a features forward");
  }
  if (stats != nullptr && (static_cast<int>(stats->grad2d_norm_sum.size()) != n ||
                           static_cast<int>(stats->visible_count.size()) != n)) {
    throw std::invalid_argument("splat::RenderBackward: DensifyStats not sized to the surfel count");
  }
  constexpr int kP = kProjectedGradSize;
  const int stride = kP + channels;
  const std::size_t n_entries = st.entries.size();
  // Deterministic: one record per (tile, surfel) entry, reduced per surfel in entry order (every row of
  // surfel_acc written there). Otherwise: atomics into a zeroed surfel_acc.
  const std::size_t acc_size = static_cast<std::size_t>(n) * stride;
  std::unique_ptr<T[]> surfel_acc(new T[acc_size]);
  std::unique_ptr<T[]> records;
  std::vector<unsigned char> record_used;
  if (options.deterministic) {
    records.reset(new T[n_entries * stride]);  // written before read (record_used)
    record_used.assign(n_entries, 0);
  } else {
    std::fill_n(surfel_acc.get(), acc_size, T(0));
  }
  if (UseAvx2Kernels(options)) {
    RunBackwardAvx2(surfels, width, height, options, st, og, records.get(), record_used.data(), surfel_acc.get());
  } else {
    kernels_baseline::RunBackward(surfels, width, height, options, st, og, records.get(), record_used.data(),
                                  surfel_acc.get());
  }
  // Each surfel's entries in entry order (the CSR BinSurfels made), so that the reduction runs in parallel.
  const StateVector<int>& surfel_begin = st.surfel_entry_begin;
  if (options.deterministic) {
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
    for (int i = 0; i < n; ++i) {
      if (surfel_begin[i] == surfel_begin[i + 1]) continue;  // invisible: its row is never read
      T* a = surfel_acc.get() + static_cast<std::size_t>(i) * stride;
      std::fill_n(a, stride, T(0));
      for (int e = surfel_begin[i]; e < surfel_begin[i + 1]; ++e) {
        const std::size_t k = static_cast<std::size_t>(st.surfel_entries[e]);
        if (!record_used[k]) continue;
        const T* rec = records.get() + k * stride;
        for (int c = 0; c < stride; ++c) a[c] += rec[c];
      }
    }
  }

  // Per-surfel backward of the projection, added into *grad_surfels.
  Surfels<T>& gs = *grad_surfels;
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
  for (int i = 0; i < n; ++i) {
    if (surfel_begin[i] == surfel_begin[i + 1]) continue;  // in no tile: invisible
    const T* a = surfel_acc.get() + static_cast<std::size_t>(i) * stride;
    // A surfel without any gradient from its pixels (hidden behind others, or only where the output gradient is
    // zero: most of the sun view's) adds nothing.
    bool any = false;
    for (int c = 0; c < stride; ++c) any |= a[c] != T(0);
    if (!any) continue;
    ProjectedGrad<T> pg;
    std::copy(a, a + kP, &pg.x0[0]);
    T g_b[2] = {T(0), T(0)};
    // The forward's projection of the surfel is in the state: only its frame is recomputed.
    BackwardProjectedSurfel(st.projected[static_cast<std::size_t>(i)], surfels.quats.data() + 4 * i,
                            surfels.log_scales.data() + 2 * i, st.camera, pg, gs.means_in_tile.data() + 3 * i,
                            gs.quats.data() + 4 * i, gs.log_scales.data() + 2 * i, &gs.opacity_logits[i], g_b);
    for (int c = 0; c < channels; ++c) gs.features(i, c) += a[kP + c];
  }
  // dL/db = sum of dL/dx0 over surfels: per block of kSumBlock surfels in index order, then the blocks in
  // order (the same sums on any thread count). The densification statistics on the way.
  const int blocks = (n + kSumBlock - 1) / kSumBlock;
  std::vector<double> block_b(2 * static_cast<std::size_t>(blocks), 0.0);
#pragma omp parallel for schedule(static) if (n >= kMinParallelSurfels)
  for (int blk = 0; blk < blocks; ++blk) {
    double b0 = 0.0, b1 = 0.0;
    for (int i = blk * kSumBlock; i < std::min(n, (blk + 1) * kSumBlock); ++i) {
      if (surfel_begin[i] == surfel_begin[i + 1]) continue;  // invisible: a zero gradient
      const T* a = surfel_acc.get() + static_cast<std::size_t>(i) * stride;
      const double ax = static_cast<double>(a[0]), ay = static_cast<double>(a[1]);
      b0 += ax;
      b1 += ay;
      if (stats != nullptr) {
        stats->grad2d_norm_sum[i] += std::sqrt(ax * ax + ay * ay);
        stats->visible_count[i] += 1;
      }
    }
    block_b[2 * static_cast<std::size_t>(blk)] = b0;
    block_b[2 * static_cast<std::size_t>(blk) + 1] = b1;
  }
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  for (int blk = 0; blk < blocks; ++blk) {
    b[0] += block_b[2 * static_cast<std::size_t>(blk)];
    b[1] += block_b[2 * static_cast<std::size_t>(blk) + 1];
  }
  *grad_b += b;
}

RenderOutputs<double> RenderDense(const Surfels<double>& surfels, const AffineCamera& camera,
                                  const RenderOptions& options) {
  CheckInputs(surfels, camera);
  const int n = surfels.size(), channels = surfels.channels();
  const int width = camera.width, height = camera.height;
  const PairCamera<double> pc = MakePairCamera<double>(camera, options.depth_measure);
  StateVector<ProjectedSurfel<double>> proj;
  ProjectAll(surfels, pc, 0, 0, &proj);  // no culling: the reference projects every surfel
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
template void RenderBackwardAdd<float>(const Surfels<float>&, const AffineCamera&, const RenderOptions&,
                                       const RenderState<float>&, const OutputGrads<float>&, Surfels<float>*,
                                       Eigen::Vector2d*, DensifyStats*);
template void RenderBackwardAdd<double>(const Surfels<double>&, const AffineCamera&, const RenderOptions&,
                                        const RenderState<double>&, const OutputGrads<double>&, Surfels<double>*,
                                        Eigen::Vector2d*, DensifyStats*);
template RenderOutputs<float> RenderCpu<float>(const Surfels<float>&, const AffineCamera&, const RenderOptions&,
                                               RenderState<float>*);
template RenderOutputs<double> RenderCpu<double>(const Surfels<double>&, const AffineCamera&, const RenderOptions&,
                                                 RenderState<double>*);
template void RenderBackwardAddCpu<float>(const Surfels<float>&, const AffineCamera&, const RenderOptions&,
                                          const RenderState<float>&, const OutputGrads<float>&, Surfels<float>*,
                                          Eigen::Vector2d*, DensifyStats*);
template void RenderBackwardAddCpu<double>(const Surfels<double>&, const AffineCamera&, const RenderOptions&,
                                           const RenderState<double>&, const OutputGrads<double>&,
                                           Surfels<double>*, Eigen::Vector2d*, DensifyStats*);

}  // namespace satsplat::splat
