#pragma once
// The differentiable 2DGS surfel rasterizer under an affine camera (CPU backend) and its dense reference.
//
// Forward: per-surfel projection (pair_math.h), binning into 16x16 tiles by the surfel's pixel AABB in one global
// order by centre depth d . p, ties by index, so that each tile's list comes out sorted (under an affine camera
// the depth of a surfel is linear in the pixel, so two surfels can swap order across a tile; sorting by centre
// depth is the standard 3DGS/2DGS choice and is what the dense reference does too), then front-to-back blending
// per pixel with early stop and alpha skip.
//
// Outputs (each on request), for the blending weights w_i = alpha_i T_i of a pixel:
//   features   sum w_i f_i                                  (C channels)
//   depth      sum w_i z_i, z_i = value of surfel i at the pixel: depth d . P(u, v) or altitude P(u, v).z
//              (RenderOptions::depth_measure); not divided by alpha, like 2DGS
//   alpha      1 - T_final = sum w_i
//   normal     sum w_i n_i (world normal, each flipped to face the camera)
//   distortion sum_{i,j} w_i w_j (z_i - z_j)^2 = 2 (W0 W2 - W1^2), W_k = sum w_i z_i^k. 2DGS's distortion in
//              its implemented (squared, order-free) form, on raw depth (metres^2; an affine camera has no
//              near/far planes to normalise with)
//   median     z of the last contributor whose transmittance before blending is > 0.5 (2DGS); 0 for no contributor
// The value z of a surfel whose low-pass filter wins at a pixel is its centre value (the intersection of a
// surfel seen edge-on is meaningless).
//
// Backward: back-to-front per pixel from the stored final transmittance and the count of contributors, as
// 3DGS/2DGS; per-tile per-surfel partial sums, reduced in a fixed order in deterministic mode (the default) or
// with atomic adds otherwise.
//
// CPU layout: OpenMP over tiles; within a tile each surfel visits only the pixels of its per-row spans (the exact
// row extent of its ellipse and low-pass disc), in branch-free loops that vectorise (raster_kernels.inc, built
// for baseline x86-64 and for AVX2 + FMA, chosen at run time). Projected surfels and their features are gathered
// in tile-entry order so the tile loops read memory sequentially.

#include <cstdint>
#include <memory>
#include <type_traits>
#include <utility>
#include <vector>

#include "splat/camera.h"
#include "splat/pair_math.h"
#include "splat/surfels.h"

namespace satsplat::splat {

class RasterBackend;  // splat/backend.h

enum class DepthMeasure {
  kViewDepth,  // z = d . P(u, v): depth along the view direction (larger = further from the camera)
  kAltitude,   // z = P(u, v).z: tile-frame altitude (what the sun camera and the main altitude map render)
};

struct RenderOptions {
  bool features = true;
  bool depth = false;
  bool alpha = false;
  bool normal = false;
  bool distortion = false;
  bool median = false;
  DepthMeasure depth_measure = DepthMeasure::kViewDepth;
  // Backward reduces per-tile partial gradients in a fixed order (bitwise reproducible for any thread count).
  bool deterministic = true;
  // The tile loops exist for baseline x86-64 (SSE2) and for AVX2 + FMA; kAuto picks AVX2 where the CPU has it.
  // kBaseline forces the portable kernels (tests cover both).
  enum class Kernels { kAuto, kBaseline };
  Kernels kernels = Kernels::kAuto;
  // Where Render and RenderBackward(Add) run (splat/backend.h): null, the default, is this file's CPU rasterizer;
  // a backend (CpuBackend(), a CUDA device's) takes float surfels only. Not owned; it outlives the render.
  const RasterBackend* backend = nullptr;
};

template <typename T>
struct RenderOutputs {
  Image<T> features;    // C x H x W
  Image<T> depth;       // 1 x H x W
  Image<T> alpha;       // 1 x H x W
  Image<T> normal;      // 3 x H x W
  Image<T> distortion;  // 1 x H x W
  Image<T> median;      // 1 x H x W
};
// Gradients of a loss with respect to the outputs; empty images count as zero.
template <typename T>
using OutputGrads = RenderOutputs<T>;

// Per-surfel statistics for densification, accumulated over backward calls.
struct DensifyStats {
  std::vector<double> grad2d_norm_sum;  // sum over views of |dL/dx0| (pixels)
  std::vector<int> visible_count;       // number of views in which the surfel touched at least one tile
  void Reset(int count);
};

// Pixels [c0, c1] x [r0, r1] (inclusive) that a surfel may touch with alpha >= kAlphaMin; empty when c1 < c0.
struct PixelRect {
  int c0 = 0, c1 = -1, r0 = 0, r1 = -1;
  bool empty() const { return c1 < c0 || r1 < r0; }
};

// An allocator whose new elements are default-initialised, i.e. left unwritten for trivial types: a vector's
// resize then costs no zeroing pass. For the render state's buffers, each written whole before it is read (a
// fresh state per render would otherwise zero some 30 MB per view of a 100k-surfel tile, on one thread).
template <typename T>
struct DefaultInitAllocator : std::allocator<T> {
  template <typename U>
  struct rebind {
    using other = DefaultInitAllocator<U>;
  };
  DefaultInitAllocator() = default;
  template <typename U>
  DefaultInitAllocator(const DefaultInitAllocator<U>&) noexcept {}  // NOLINT(google-explicit-constructor)
  template <typename U>
  void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
    ::new (static_cast<void*>(p)) U;
  }
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};
template <typename T>
using StateVector = std::vector<T, DefaultInitAllocator<T>>;

// What the forward keeps for the backward (opaque to callers).
template <typename T>
struct RenderState {
  int tiles_x = 0, tiles_y = 0;
  PairCamera<T> camera{};
  StateVector<ProjectedSurfel<T>> projected;
  StateVector<int> tile_begin;             // tiles_x * tiles_y + 1 offsets into entries
  StateVector<int> entries;                // surfel index per (tile, rank), depth-sorted within a tile
  StateVector<int> surfel_entry_begin;     // n + 1 offsets into surfel_entries
  StateVector<int> surfel_entries;         // per surfel, its entries (indices k into entries), ascending
  StateVector<ProjectedSurfel<T>> binned;  // projected[entries[k]], gathered in entry order
  StateVector<T> binned_features;          // features of entries[k], gathered in entry order
  StateVector<PixelRect> binned_rect;      // the image pixels of entries[k]'s surfel, in entry order
  StateVector<T> final_transmittance;      // per pixel
  StateVector<int> n_contrib;              // per pixel: entry rank (within its tile) of the last contributor + 1
  StateVector<int> median_rank;            // per pixel: entry rank of the median contributor, -1 for none
  StateVector<T> blended_depth;            // per pixel W1 (kept when distortion is requested)
  StateVector<T> blended_depth2;           // per pixel W2 (kept when distortion is requested)
  std::int64_t pairs_evaluated = 0;        // (surfel, pixel) pairs the forward evaluated
  double setup_seconds = 0;                // projection, binning and depth sort of the last forward
  double raster_seconds = 0;               // per-pixel blending of the last forward
  // The backend whose forward filled the state (RenderOptions::backend; null: the CPU functions), and a device
  // backend's own state (opaque; the fields above are the CPU's and stay empty then).
  const RasterBackend* backend = nullptr;
  std::shared_ptr<void> device;
};

template <typename T>
struct RenderGrads {
  Surfels<T> surfels;
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
};

// Tiled forward on options.backend (null: RenderCpu). `state` may be null when no backward follows.
template <typename T>
RenderOutputs<T> Render(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                        RenderState<T>* state = nullptr);

// Backward of Render for the same inputs, options and state (a state from another backend is
// std::invalid_argument). Gradients are written (not accumulated) into `grads`;
// `stats` (optional, sized to the surfel count) is accumulated.
template <typename T>
void RenderBackward(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                    const RenderState<T>& state, const OutputGrads<T>& output_grads, RenderGrads<T>* grads,
                    DensifyStats* stats = nullptr);

// RenderBackward added into existing gradients: *grad_surfels (sized like `surfels`, else std::invalid_argument)
// and *grad_b are added to, so that the renders of one step share one gradient without a sum per render.
template <typename T>
void RenderBackwardAdd(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                       const RenderState<T>& state, const OutputGrads<T>& output_grads, Surfels<T>* grad_surfels,
                       Eigen::Vector2d* grad_b, DensifyStats* stats = nullptr);

// The CPU rasterizer itself, whatever options.backend says (Render and RenderBackwardAdd without a backend, and
// CpuBackend()).
template <typename T>
RenderOutputs<T> RenderCpu(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                           RenderState<T>* state = nullptr);
template <typename T>
void RenderBackwardAddCpu(const Surfels<T>& surfels, const AffineCamera& camera, const RenderOptions& options,
                          const RenderState<T>& state, const OutputGrads<T>& output_grads,
                          Surfels<T>* grad_surfels, Eigen::Vector2d* grad_b, DensifyStats* stats = nullptr);

// Dense double-precision reference: every pixel against every surfel, in one global front-to-back order
// (centre depth, ties by index), with the same per-pair function. For tests and as a benchmark floor.
RenderOutputs<double> RenderDense(const Surfels<double>& surfels, const AffineCamera& camera,
                                  const RenderOptions& options);

// The camera as the per-pair math sees it.
template <typename T>
PairCamera<T> MakePairCamera(const AffineCamera& camera, DepthMeasure measure);

}  // namespace satsplat::splat
