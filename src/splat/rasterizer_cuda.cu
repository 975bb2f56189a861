// The CUDA rasterizer's kernels and their launches (rasterizer_cuda.h describes the design). Every per-surfel
// and per-pair function is pair_math.h's, as in the CPU rasterizer (rasterizer.cc, raster_kernels.inc), whose
// loops these kernels follow step for step; the comments name the CPU code each step mirrors.
#include <cuda_runtime.h>

#include <algorithm>
#include <climits>
#include <cstddef>
#include <cstdint>
#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_scan.cuh>
#include <cuda/std/functional>
#include <map>
#include <mutex>
#include <stdexcept>
#include <string>
#include <utility>

#include "splat/pair_math.h"
#include "splat/rasterizer_cuda_kernels.h"

namespace satsplat::splat::cuda_detail {

namespace {

// Threads of a tile block: one per pixel of a kTileSize x kTileSize tile; also the size of a shared-memory batch
// of surfels (each thread loads one).
constexpr int kTilePixels = kTileSize * kTileSize;
constexpr int kWarpSize = 32;
constexpr unsigned kFullWarpMask = 0xffffffffu;
constexpr int kTileWarps = kTilePixels / kWarpSize;
static_assert(kTilePixels % kWarpSize == 0, "a tile block is whole warps");
// A binning key is (tile << kTileShift) | the 32 ordered bits of the centre depth.
constexpr int kTileShift = 32;
// Threads per block of the one-thread-per-surfel (and per-entry) kernels.
constexpr int kLinearBlock = 256;
// Shared memory for the deterministic backward's per-warp partial sums: kTileWarps partial records per entry for
// up to kMaxPartialEntries entries at a time (fewer when the records are long), beside the ~26 KB of the batch.
constexpr int kPartialBytes = 16 * 1024;
constexpr int kMaxPartialEntries = 32;
// The kernels' channel parameter kC, as raster_kernels.inc's: the albedo case compiled for 3 channels, 0 = the
// surfels' channel count at run time (features read from global memory), kNoFeatures = no feature read or written.
constexpr int kSpecialisedChannels = 3;
constexpr int kGenericChannels = 0;
constexpr int kNoFeatures = -1;

void Check(cudaError_t err, const char* what) {
  if (err != cudaSuccess) {
    throw std::runtime_error(std::string("splat CUDA rasterizer: ") + what + ": " + cudaGetErrorName(err) + ": " +
                             cudaGetErrorString(err));
  }
}

// Grid size of a one-thread-per-item launch.
unsigned Blocks(long long items) { return static_cast<unsigned>((items + kLinearBlock - 1) / kLinearBlock); }

// Device blocks kept for reuse: cudaMalloc and cudaFree cost a millisecond or more and cudaFree synchronises,
// while a training step allocates the same sizes every render (and a backward some ten scratch buffers). Freed
// blocks go to a per-device cache; a request takes the smallest cached block of at least its size and at most
// kPoolMaxSlack times it (so the cache never holds a request at twice its size, which the memory plan would not
// foresee), else a new block of the request rounded up to kPoolGranule. When cudaMalloc runs out of memory the
// cache is released and the allocation tried once more. Never destroyed (blocks outlive static destructors).
constexpr std::size_t kPoolGranule = 512;
constexpr double kPoolMaxSlack = 1.25;

class BlockPool {
 public:
  static BlockPool& Get() {
    static BlockPool* pool = new BlockPool();  // leaked on purpose: see above
    return *pool;
  }
  // A block of at least `bytes` on the current device; its size in *capacity, the device in *device.
  void* Take(std::size_t bytes, std::size_t* capacity, int* owner) {
    const int device = CurrentDevice();
    *owner = device;
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      auto& cache = cached_[device];
      auto it = cache.lower_bound(bytes);
      if (it != cache.end() && static_cast<double>(it->first) <= kPoolMaxSlack * static_cast<double>(bytes)) {
        void* ptr = it->second;
        *capacity = it->first;
        cached_bytes_[device] -= it->first;
        cache.erase(it);
        return ptr;
      }
    }
    const std::size_t size = (bytes + kPoolGranule - 1) / kPoolGranule * kPoolGranule;
    void* ptr = nullptr;
    cudaError_t err = cudaMalloc(&ptr, size);
    if (err == cudaErrorMemoryAllocation) {
      cudaGetLastError();  // clear it, release the cache, try once more
      Release(device);
      err = cudaMalloc(&ptr, size);
    }
    Check(err, "cudaMalloc");
    *capacity = size;
    return ptr;
  }
  // Back to the cache of the device it came from (`device`, Take's *owner), whichever device is current now: a
  // render state may be destroyed after another call switched devices.
  void Give(void* ptr, std::size_t capacity, int device) {
    if (ptr == nullptr) return;
    const std::lock_guard<std::mutex> lock(mutex_);
    cached_[device].emplace(capacity, ptr);
    cached_bytes_[device] += capacity;
  }
  std::size_t CachedBytes() {
    const int device = CurrentDevice();
    const std::lock_guard<std::mutex> lock(mutex_);
    return cached_bytes_[device];
  }
  static int CurrentDevice() {
    int device = 0;
    Check(cudaGetDevice(&device), "cudaGetDevice");
    return device;
  }
  void Release(int device) {
    const std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [size, ptr] : cached_[device]) cudaFree(ptr);
    cached_[device].clear();
    cached_bytes_[device] = 0;
  }

 private:
  std::mutex mutex_;
  std::map<int, std::multimap<std::size_t, void*>> cached_;
  std::map<int, std::size_t> cached_bytes_;
};

// An untyped device allocation that grows on demand and keeps its memory for the next render; its blocks come
// from and go back to the BlockPool.
class DeviceBuffer {
 public:
  DeviceBuffer() = default;
  ~DeviceBuffer() {
    if (ptr_ == nullptr) return;
    try {
      BlockPool::Get().Give(ptr_, capacity_, device_);
    } catch (...) {  // no throw from a destructor; a block lost here leaks at worst
    }
  }
  DeviceBuffer(const DeviceBuffer&) = delete;
  DeviceBuffer& operator=(const DeviceBuffer&) = delete;

  // At least `bytes` (contents undefined after a growth).
  void Reserve(std::size_t bytes) {
    if (bytes <= capacity_) return;
    if (ptr_ != nullptr) BlockPool::Get().Give(ptr_, capacity_, device_);
    ptr_ = nullptr;
    capacity_ = 0;
    ptr_ = BlockPool::Get().Take(bytes, &capacity_, &device_);
  }
  template <typename T>
  T* Reserve(std::size_t count) {
    Reserve(count * sizeof(T));
    return Get<T>();
  }
  template <typename T>
  T* Get() const {
    return static_cast<T*>(ptr_);
  }
  void Zero(std::size_t bytes) {
    if (bytes > 0) Check(cudaMemset(ptr_, 0, bytes), "cudaMemset");
  }
  std::size_t capacity() const { return capacity_; }

 private:
  void* ptr_ = nullptr;
  std::size_t capacity_ = 0;
  int device_ = 0;  // the device ptr_ lives on
};

// The copies into and out of the device buffers: `src` of Upload and `dst` of Download may be host or device
// memory (a device-resident caller's buffers), the direction inferred from the pointers (unified addressing).
void Upload(void* dst, const void* src, std::size_t bytes) {
  if (bytes > 0) Check(cudaMemcpy(dst, src, bytes, cudaMemcpyDefault), "cudaMemcpy to device");
}
void Download(void* dst, const void* src, std::size_t bytes) {
  if (bytes > 0) Check(cudaMemcpy(dst, src, bytes, cudaMemcpyDefault), "cudaMemcpy from device");
}
void CheckLaunch(const char* kernel) { Check(cudaGetLastError(), kernel); }

// Pixels [c0, c1] x [r0, r1] (inclusive) of the image a surfel may touch (rasterizer.h's PixelRect).
struct DeviceRect {
  int c0, c1, r0, r1;
};

}  // namespace

struct DeviceState {
  // False from the start of a forward until it has finished: a forward that failed part-way (a cudaMalloc out of
  // memory) leaves a state that no backward may read.
  bool valid = false;
  int n = 0, channels = 0, width = 0, height = 0, tiles_x = 0, tiles_y = 0, entries = 0;
  PairCamera<float> camera{};
  bool features = false, distortion = false;
  // Surfels (features only when rendered).
  DeviceBuffer means, quats, log_scales, logits, surfel_features;
  // Per surfel: projection, pixel rect, tile count (n + 1, the last 0) and its exclusive scan (n + 1 offsets into
  // the entries: each surfel's entries, ascending, are the CSR that the deterministic reduction reads).
  DeviceBuffer projected, rects, tile_count, entry_begin;
  // Per entry: the surfel index, sorted by (tile, centre depth, index); per tile its entry range [x, y).
  DeviceBuffer entry_surfel, tile_range;
  // Per pixel (rasterizer.h's RenderState fields of the same names).
  DeviceBuffer final_transmittance, n_contrib, median_rank, blended_depth, blended_depth2;
  // The forward's scratch: sort keys and values (before and after) and CUB's temporary storage, the outputs.
  DeviceBuffer keys_in, keys_out, values_in, temp, out_features, out_depth, out_alpha, out_normal, out_distortion,
      out_median;
};

void DestroyDeviceState(DeviceState* state) { delete state; }

std::size_t StateBytes(const DeviceState& s) {
  std::size_t bytes = 0;
  for (const DeviceBuffer* b : {&s.means,           &s.quats,        &s.log_scales,    &s.logits,
                                &s.surfel_features, &s.projected,    &s.rects,         &s.tile_count,
                                &s.entry_begin,     &s.entry_surfel, &s.tile_range,    &s.final_transmittance,
                                &s.n_contrib,       &s.median_rank,  &s.blended_depth, &s.blended_depth2,
                                &s.keys_in,         &s.keys_out,     &s.values_in,     &s.temp,
                                &s.out_features,    &s.out_depth,    &s.out_alpha,     &s.out_normal,
                                &s.out_distortion,  &s.out_median})
    bytes += b->capacity();
  return bytes;
}

StateInfo Info(const DeviceState& s) {
  StateInfo info;
  info.valid = s.valid;
  info.count = s.n;
  info.channels = s.channels;
  info.width = s.width;
  info.height = s.height;
  info.features = s.features;
  info.distortion = s.distortion;
  return info;
}

bool DeviceAvailable() {
  int count = 0;
  const cudaError_t err = cudaGetDeviceCount(&count);
  if (err != cudaSuccess) {
    cudaGetLastError();  // clear the (non-sticky) error of a missing driver or device
    return false;
  }
  return count > 0;
}

int DeviceCount() {
  int count = 0;
  if (cudaGetDeviceCount(&count) != cudaSuccess) {
    cudaGetLastError();
    return 0;
  }
  return count;
}

void SelectDevice(int device) { Check(cudaSetDevice(device), "cudaSetDevice"); }

void ReleaseCachedBlocks() { BlockPool::Get().Release(BlockPool::CurrentDevice()); }

std::size_t FreeDeviceBytes() {
  std::size_t free_bytes = 0, total_bytes = 0;
  Check(cudaMemGetInfo(&free_bytes, &total_bytes), "cudaMemGetInfo");
  return free_bytes + BlockPool::Get().CachedBytes();  // the cache's blocks are this process's to reuse
}

namespace {

// The largest value over the warp's 32 lanes (every lane active): the sm_80 warp reduction where there is one, a
// butterfly of shuffles below it (sm_75, CUDA 13's oldest target, e.g. the T4: built only when asked,
// -DCMAKE_CUDA_ARCHITECTURES=75;80;90; the default is 80;90).
__device__ int WarpMax(int v) {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 800
  return __reduce_max_sync(kFullWarpMask, v);
#else
  for (int offset = 16; offset > 0; offset /= 2) v = max(v, __shfl_xor_sync(kFullWarpMask, v, offset));
  return v;
#endif
}

// ---- Projection and binning ------------------------------------------------------------------------------------

// The surfel's pixel rect on the image (pair_math.h's SurfelPixelBounds, as the CPU's SurfelRect).
__device__ DeviceRect SurfelPixelRect(const ProjectedSurfel<float>& s, int width, int height) {
  DeviceRect r{0, -1, 0, -1};
  SurfelPixelBounds(s, 0, width - 1, 0, height - 1, &r.c0, &r.c1, &r.r0, &r.r1);
  return r;
}

__device__ bool RectEmpty(const DeviceRect& r) { return r.c1 < r.c0 || r.r1 < r.r0; }

// One thread per surfel: the projection, its pixel rect and its number of tiles (BinSurfels' tile rect area).
// The CPU's ProjectAll also skips the projection of surfels that cannot reach the image; their rect is empty
// either way, so the projection of every surfel gives the same tile lists.
__global__ void ProjectKernel(int n, const float* means, const float* quats, const float* log_scales,
                              const float* logits, PairCamera<float> camera, int width, int height,
                              ProjectedSurfel<float>* projected, DeviceRect* rects, int* tile_count) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  ProjectedSurfel<float> s;
  ProjectSurfel(means + 3 * i, quats + 4 * i, log_scales + 2 * i, logits[i], camera, &s,
                static_cast<SurfelFrame<float>*>(nullptr));
  projected[i] = s;
  const DeviceRect r = SurfelPixelRect(s, width, height);
  rects[i] = r;
  tile_count[i] =
      RectEmpty(r) ? 0 : (r.c1 / kTileSize - r.c0 / kTileSize + 1) * (r.r1 / kTileSize - r.r0 / kTileSize + 1);
}

// One thread per surfel: its keys (tile << 32 | ordered depth bits) and values (the surfel index) at its offset,
// tiles in ascending order. The keys are laid out in surfel-index order, so the stable sort that follows leaves
// equal depths within a tile in index order: the CPU's (centre depth, index) order.
__global__ void EmitKeysKernel(int n, const ProjectedSurfel<float>* projected, const DeviceRect* rects,
                               const long long* entry_begin, int tiles_x, std::uint64_t* keys, int* values) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  int j = static_cast<int>(entry_begin[i]);  // the total is checked to fit an int
  if (j == entry_begin[i + 1]) return;
  const DeviceRect r = rects[i];
  const std::uint64_t depth = OrderedBits(projected[i].sort_depth);
  for (int ty = r.r0 / kTileSize; ty <= r.r1 / kTileSize; ++ty) {
    for (int tx = r.c0 / kTileSize; tx <= r.c1 / kTileSize; ++tx) {
      keys[j] = (static_cast<std::uint64_t>(ty * tiles_x + tx) << kTileShift) | depth;
      values[j] = i;
      ++j;
    }
  }
}

// One thread per sorted entry: the first and one-past-last entry of each tile (tiles without entries keep the
// zero fill, an empty range).
__global__ void TileRangeKernel(int entries, const std::uint64_t* keys, int2* ranges) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= entries) return;
  const int tile = static_cast<int>(keys[k] >> kTileShift);
  if (k == 0 || static_cast<int>(keys[k - 1] >> kTileShift) != tile) ranges[tile].x = k;
  if (k == entries - 1 || static_cast<int>(keys[k + 1] >> kTileShift) != tile) ranges[tile].y = k + 1;
}

// The pixel of this thread in its tile's 16 x 16 block, as both tile kernels index it.
struct TilePixel {
  int tid, col, row;
  bool inside;             // within the image (the last tiles' blocks overhang it)
  std::size_t plane, pix;  // pixels per plane; this pixel's index (0 outside)
  float px, py;
};

__device__ TilePixel MakeTilePixel(int tiles_x, int width, int height) {
  TilePixel t;
  const int tile = blockIdx.x;
  t.tid = threadIdx.y * kTileSize + threadIdx.x;
  t.col = (tile % tiles_x) * kTileSize + threadIdx.x;
  t.row = (tile / tiles_x) * kTileSize + threadIdx.y;
  t.inside = t.col < width && t.row < height;
  t.plane = static_cast<std::size_t>(width) * height;
  t.pix = t.inside ? static_cast<std::size_t>(t.row) * width + t.col : 0;
  t.px = static_cast<float>(t.col);
  t.py = static_cast<float>(t.row);
  return t;
}

// Surfel i into slot `slot` of a tile kernel's shared-memory batch (its features only for kC > 0).
template <int kC>
__device__ void LoadBatchEntry(int i, int slot, const ProjectedSurfel<float>* projected, const DeviceRect* rects,
                               const float* features, ProjectedSurfel<float>* batch, DeviceRect* batch_rect,
                               int* batch_surfel, float* batch_feat) {
  batch[slot] = projected[i];
  batch_rect[slot] = rects[i];
  batch_surfel[slot] = i;
  if constexpr (kC > 0)
    for (int c = 0; c < kC; ++c) batch_feat[slot * kC + c] = features[static_cast<std::size_t>(i) * kC + c];
}

// ---- Forward ---------------------------------------------------------------------------------------------------

struct ForwardParams {
  int tiles_x, width, height, channels;
  // Normal, distortion or median requested (ForwardSpan's kExtras): only then is the median rank recorded, so
  // that a median gradient after a forward without them finds none, as on the CPU.
  bool extras;
  const int2* ranges;
  const int* entry_surfel;
  const ProjectedSurfel<float>* projected;
  const DeviceRect* rects;
  const float* features;  // n x channels, null without features
  float* out_features;    // planes, null when not requested (zero-filled for the generic channel count)
  float* out_depth;
  float* out_alpha;
  float* out_normal;
  float* out_distortion;
  float* out_median;
  float* final_transmittance;
  int* n_contrib;
  int* median_rank;
  float* blended_depth;  // null unless distortion
  float* blended_depth2;
};

// One block per tile, one thread per pixel: ForwardTile / ForwardSpan (raster_kernels.inc) for one pixel. A
// pair outside the surfel's pixel rect is skipped as there; the CPU's per-row spans only drop pairs that
// EvalPair rejects, so every pair is evaluated here without them.
template <int kC>
__global__ void __launch_bounds__(kTilePixels) ForwardKernel(ForwardParams p) {
  constexpr int kFeat = kC > 0 ? kC : 1;
  __shared__ ProjectedSurfel<float> batch[kTilePixels];
  __shared__ DeviceRect batch_rect[kTilePixels];
  __shared__ int batch_surfel[kTilePixels];
  __shared__ float batch_feat[kTilePixels * kFeat];
  const TilePixel t = MakeTilePixel(p.tiles_x, p.width, p.height);
  const int tid = t.tid, col = t.col, row = t.row;
  const bool inside = t.inside;
  const std::size_t plane = t.plane, pix = t.pix;
  const float px = t.px, py = t.py;
  const int2 range = p.ranges[blockIdx.x];

  float trans = 1.0f, val = 0.0f, val2 = 0.0f, med = 0.0f;
  float nrm[3] = {0.0f, 0.0f, 0.0f};
  float feat[kFeat];
  for (int c = 0; c < kFeat; ++c) feat[c] = 0.0f;
  int ncontrib = 0, medrank = -1;
  bool done = !inside;
  for (int base = range.x; base < range.y; base += kTilePixels) {
    // Every pixel stopped (ForwardTile's `active`): the tile is finished. Also the barrier before the batch is
    // overwritten.
    if (__syncthreads_count(done ? 1 : 0) == kTilePixels) break;
    const int k = base + tid;
    if (k < range.y) {
      const int i = p.entry_surfel[k];
      LoadBatchEntry<kC>(i, tid, p.projected, p.rects, p.features, batch, batch_rect, batch_surfel, batch_feat);
    }
    __syncthreads();
    const int count = min(kTilePixels, range.y - base);
    for (int j = 0; j < count && !done; ++j) {
      const DeviceRect& r = batch_rect[j];
      if (col < r.c0 || col > r.c1 || row < r.r0 || row > r.r1) continue;
      const ProjectedSurfel<float>& s = batch[j];
      PairEval<float> e;
      if (!EvalPair(s, px, py, &e)) continue;
      const float t_before = trans;
      const float t_after = t_before * (1.0f - e.alpha);
      if (t_after < static_cast<float>(kTransmittanceMin)) {
        done = true;  // early stop: this pair is not blended (ForwardSpan's `stop`)
        break;
      }
      const float w = e.alpha * t_before;
      const int rank = base - range.x + j;
      if constexpr (kC > 0) {
        for (int c = 0; c < kC; ++c) feat[c] += w * batch_feat[j * kC + c];
      } else if constexpr (kC == kGenericChannels) {
        const float* f = p.features + static_cast<std::size_t>(batch_surfel[j]) * p.channels;
        for (int c = 0; c < p.channels; ++c) p.out_features[c * plane + pix] += w * f[c];
      }
      val += w * e.value;
      val2 += w * e.value * e.value;
      for (int c = 0; c < 3; ++c) nrm[c] += w * s.normal[c];
      if (p.extras && t_before > 0.5f) {
        med = e.value;
        medrank = rank;
      }
      trans = t_after;
      ncontrib = rank + 1;
    }
  }
  if (!inside) return;
  // ForwardTile's write-out.
  p.final_transmittance[pix] = trans;
  p.n_contrib[pix] = ncontrib;
  p.median_rank[pix] = medrank;
  if (p.blended_depth != nullptr) {
    p.blended_depth[pix] = val;
    p.blended_depth2[pix] = val2;
  }
  const float a = 1.0f - trans;
  if constexpr (kC > 0) {
    if (p.out_features != nullptr)
      for (int c = 0; c < kC; ++c) p.out_features[c * plane + pix] = feat[c];
  }
  if (p.out_depth != nullptr) p.out_depth[pix] = val;
  if (p.out_alpha != nullptr) p.out_alpha[pix] = a;
  if (p.out_normal != nullptr)
    for (int c = 0; c < 3; ++c) p.out_normal[c * plane + pix] = nrm[c];
  if (p.out_distortion != nullptr) p.out_distortion[pix] = 2.0f * (a * val2 - val * val);
  if (p.out_median != nullptr) p.out_median[pix] = med;
}

// ---- Backward --------------------------------------------------------------------------------------------------

struct BackwardParams {
  int tiles_x, width, height, channels, stride;  // stride = kProjectedGradSize + channels
  int partial_entries;                           // deterministic: entries per flush of the partial sums
  const int2* ranges;
  const int* entry_surfel;
  const ProjectedSurfel<float>* projected;
  const DeviceRect* rects;
  const float* features;  // n x channels, null without feature gradients
  const float* final_transmittance;
  const int* n_contrib;
  const int* median_rank;
  const float* blended_depth;  // null unless the forward rendered distortion
  const float* blended_depth2;
  const float* g_features;  // output gradient planes, null = zero
  const float* g_depth;
  const float* g_alpha;
  const float* g_normal;
  const float* g_distortion;
  const float* g_median;
  float* records;     // deterministic: per entry `stride` sums (zero-filled)
  float* surfel_acc;  // otherwise: per surfel `stride` sums (zero-filled), added to atomically
};

__device__ float WarpSum(float v) {
  for (int offset = kWarpSize / 2; offset > 0; offset /= 2) v += __shfl_down_sync(kFullWarpMask, v, offset);
  return v;  // in lane 0
}

__device__ float PlaneOr0(const float* plane_data, std::size_t index, bool inside) {
  return plane_data != nullptr && inside ? plane_data[index] : 0.0f;
}

// One block per tile, one thread per pixel: BackwardAllTiles / BackwardSpan (raster_kernels.inc) for one pixel,
// back to front over the ranks below the tile's largest contributor count. The pair's gradient is pair_math.h's
// BackwardPair (the CPU spans compute the same, branch-free). Per entry the block's pixels are summed per warp
// (a fixed shuffle tree); deterministic mode stores the warp sums in shared memory and adds them in warp order
// into the entry's record, otherwise lane 0 of each warp adds its sums atomically to the surfel's.
template <int kC, bool kDeterministic>
__global__ void __launch_bounds__(kTilePixels) BackwardKernel(BackwardParams p) {
  constexpr int kFeat = kC > 0 ? kC : 1;
  constexpr int kP = kProjectedGradSize;
  __shared__ ProjectedSurfel<float> batch[kTilePixels];
  __shared__ DeviceRect batch_rect[kTilePixels];
  __shared__ int batch_surfel[kTilePixels];
  __shared__ float batch_feat[kTilePixels * kFeat];
  __shared__ int tile_last;
  extern __shared__ float partial[];  // deterministic: [partial_entries][kTileWarps][stride]
  const TilePixel t = MakeTilePixel(p.tiles_x, p.width, p.height);
  const int tid = t.tid, col = t.col, row = t.row;
  const int lane = tid % kWarpSize, warp = tid / kWarpSize;
  const bool inside = t.inside;
  const std::size_t plane = t.plane, pix = t.pix;
  const float px = t.px, py = t.py;
  const int2 range = p.ranges[blockIdx.x];

  // The pixel's upstream gradients (BackwardAllTiles' per-pixel set-up).
  const float t_final = inside ? p.final_transmittance[pix] : 1.0f;
  const float g_dist = PlaneOr0(p.g_distortion, pix, inside);
  float g_val = PlaneOr0(p.g_depth, pix, inside);
  float g_alpha = PlaneOr0(p.g_alpha, pix, inside);
  float g_val2 = 0.0f;
  if (g_dist != 0.0f) {
    // distortion = 2 (W0 W2 - W1^2), W0 = 1 - T_final
    g_val += -4.0f * p.blended_depth[pix] * g_dist;
    g_val2 = 2.0f * (1.0f - t_final) * g_dist;
    g_alpha += 2.0f * p.blended_depth2[pix] * g_dist;
  }
  const float g_med = PlaneOr0(p.g_median, pix, inside);
  float g_nrm[3];
  bool any = (g_val != 0.0f) | (g_val2 != 0.0f) | (g_alpha != 0.0f) | (g_med != 0.0f);
  for (int c = 0; c < 3; ++c) {
    g_nrm[c] = PlaneOr0(p.g_normal, c * plane + pix, inside);
    any |= g_nrm[c] != 0.0f;
  }
  float g_feat[kFeat];
  for (int c = 0; c < kFeat; ++c) g_feat[c] = 0.0f;
  if constexpr (kC > 0) {
    for (int c = 0; c < kC; ++c) {
      g_feat[c] = PlaneOr0(p.g_features, c * plane + pix, inside);
      any |= g_feat[c] != 0.0f;
    }
  } else if constexpr (kC == kGenericChannels) {
    for (int c = 0; c < p.channels; ++c) any |= PlaneOr0(p.g_features, c * plane + pix, inside) != 0.0f;
  }
  // A pixel without any output gradient adds exactly 0: it counts as having no contributor (as on the CPU).
  const int contrib = inside && any ? p.n_contrib[pix] : 0;
  const int medrank = inside ? p.median_rank[pix] : -1;
  if (tid == 0) tile_last = 0;
  __syncthreads();
  const int warp_last = WarpMax(contrib);
  if (lane == 0) atomicMax(&tile_last, warp_last);
  __syncthreads();
  const int last = tile_last;

  float trans = t_final, acc = 0.0f;
  for (int batch_end = last; batch_end > 0; batch_end -= kTilePixels) {
    const int count = min(kTilePixels, batch_end);
    __syncthreads();  // the previous batch is no longer read
    if (tid < count) {
      const int i = p.entry_surfel[range.x + batch_end - 1 - tid];
      LoadBatchEntry<kC>(i, tid, p.projected, p.rects, p.features, batch, batch_rect, batch_surfel, batch_feat);
    }
    __syncthreads();
    for (int j = 0; j < count; ++j) {
      const int rank = batch_end - 1 - j;
      const ProjectedSurfel<float>& s = batch[j];
      const DeviceRect& r = batch_rect[j];
      ProjectedGrad<float> g;
      ZeroProjectedGrad(&g);
      float d_feat[kFeat];
      for (int c = 0; c < kFeat; ++c) d_feat[c] = 0.0f;
      float w = 0.0f;
      PairEval<float> e;
      const bool in_rect = col >= r.c0 && col <= r.c1 && row >= r.r0 && row <= r.r1;
      const bool valid = rank < contrib && in_rect && EvalPair(s, px, py, &e);
      if (valid) {
        // BackwardSpan for one pixel.
        const float inv_one_minus = 1.0f / (1.0f - e.alpha);
        const float t_before = trans * inv_one_minus;
        w = e.alpha * t_before;
        float dot = g_alpha + g_val * e.value;
        if constexpr (kC > 0) {
          for (int c = 0; c < kC; ++c) dot += g_feat[c] * batch_feat[j * kC + c];
        } else if constexpr (kC == kGenericChannels) {
          const float* f = p.features + static_cast<std::size_t>(batch_surfel[j]) * p.channels;
          for (int c = 0; c < p.channels; ++c) dot += p.g_features[c * plane + pix] * f[c];
        }
        float dl_dvalue = w * g_val;
        dot +=
            g_val2 * e.value * e.value + g_nrm[0] * s.normal[0] + g_nrm[1] * s.normal[1] + g_nrm[2] * s.normal[2];
        dl_dvalue += 2.0f * w * g_val2 * e.value + (rank == medrank ? g_med : 0.0f);
        const float dl_dalpha = t_before * dot - acc * inv_one_minus;
        acc += w * dot;
        trans = t_before;
        BackwardPair(s, e, dl_dalpha, dl_dvalue, &g);
        for (int c = 0; c < 3; ++c) g.normal[c] += w * g_nrm[c];
        if constexpr (kC > 0)
          for (int c = 0; c < kC; ++c) d_feat[c] = w * g_feat[c];
      }
      // The generic channel count's feature gradient w dL/dfeature, read again from the gradient planes.
      const auto generic_feat = [&](int c) { return valid ? w * p.g_features[c * plane + pix] : 0.0f; };
      const int n_feat = kC > 0 ? kC : (kC == kGenericChannels ? p.channels : 0);
      const bool warp_any = __any_sync(kFullWarpMask, valid);
      const float* gv = &g.x0[0];
      if constexpr (kDeterministic) {
        const int slot = j % p.partial_entries;
        float* part = partial + (static_cast<std::size_t>(slot) * kTileWarps + warp) * p.stride;
        // Every field of the record: those without a gradient (the features of a backward without feature
        // gradients) as zeros.
        for (int f = 0; f < p.stride; ++f) {
          float v = 0.0f;
          if (warp_any && f < kP + n_feat) {
            const float mine = f < kP ? gv[f] : (kC > 0 ? d_feat[(f - kP) % kFeat] : generic_feat(f - kP));
            v = WarpSum(mine);
          }
          if (lane == 0) part[f] = v;
        }
        if (slot == p.partial_entries - 1 || j == count - 1) {
          // Flush: each (entry, field) of the slots filled, its warps' sums added in warp order.
          __syncthreads();
          const int first = j - slot;
          for (int idx = tid; idx < (slot + 1) * p.stride; idx += kTilePixels) {
            const int sl = idx / p.stride, f = idx % p.stride;
            float sum = 0.0f;
            for (int wp = 0; wp < kTileWarps; ++wp)
              sum += partial[(static_cast<std::size_t>(sl) * kTileWarps + wp) * p.stride + f];
            const int entry = range.x + batch_end - 1 - (first + sl);
            p.records[static_cast<std::size_t>(entry) * p.stride + f] = sum;
          }
          __syncthreads();
        }
      } else {
        if (warp_any) {
          float* a = p.surfel_acc + static_cast<std::size_t>(batch_surfel[j]) * p.stride;
          for (int f = 0; f < kP + n_feat; ++f) {
            const float mine = f < kP ? gv[f] : (kC > 0 ? d_feat[(f - kP) % kFeat] : generic_feat(f - kP));
            const float v = WarpSum(mine);
            if (lane == 0) atomicAdd(a + f, v);
          }
        }
      }
    }
  }
}

// 0, 1, ..., count - 1.
__global__ void IotaKernel(int count, int* out) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k < count) out[k] = k;
}

// One thread per surfel: its records summed in entry order (RenderBackwardAdd's deterministic reduction).
__global__ void ReduceRecordsKernel(int n, int stride, const long long* entry_begin, const int* surfel_entries,
                                    const float* records, float* surfel_acc) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const int begin = static_cast<int>(entry_begin[i]), end = static_cast<int>(entry_begin[i + 1]);
  if (begin == end) return;
  float* a = surfel_acc + static_cast<std::size_t>(i) * stride;
  for (int c = 0; c < stride; ++c) {
    float sum = 0.0f;
    for (int e = begin; e < end; ++e) sum += records[static_cast<std::size_t>(surfel_entries[e]) * stride + c];
    a[c] = sum;
  }
}

// One thread per surfel: the backward of its projection into zero-filled gradients (RenderBackwardAdd's loop),
// and its dL/dx0 for dL/db and the densification statistics.
__global__ void BackwardProjectionKernel(int n, int channels, int stride, const long long* entry_begin,
                                         const float* surfel_acc, const ProjectedSurfel<float>* projected,
                                         const float* quats, const float* log_scales, PairCamera<float> camera,
                                         float* g_means, float* g_quats, float* g_log_scales, float* g_logits,
                                         float* g_features, float* g_x0) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const float* a = surfel_acc + static_cast<std::size_t>(i) * stride;
  g_x0[2 * i] = a[0];
  g_x0[2 * i + 1] = a[1];
  if (entry_begin[i] == entry_begin[i + 1]) return;  // in no tile: invisible
  bool any = false;
  for (int c = 0; c < stride; ++c) any |= a[c] != 0.0f;
  if (!any) return;
  ProjectedGrad<float> pg;
  float* pgv = &pg.x0[0];
  for (int c = 0; c < kProjectedGradSize; ++c) pgv[c] = a[c];
  float g_b[2] = {0.0f, 0.0f};  // dL/db is the sum of dL/dx0, taken on the host
  BackwardProjectedSurfel(projected[i], quats + 4 * i, log_scales + 2 * i, camera, pg, g_means + 3 * i,
                          g_quats + 4 * i, g_log_scales + 2 * i, &g_logits[i], g_b);
  for (int c = 0; c < channels; ++c)
    g_features[static_cast<std::size_t>(i) * channels + c] += a[kProjectedGradSize + c];
}

// Bits of a key that the radix sort must look at for values below `count`.
int KeyBits(long long count) {
  int bits = 0;
  while ((1ll << bits) < count) ++bits;
  return bits;
}

template <int kC>
void LaunchForward(const DeviceState& st, const ForwardParams& params) {
  const dim3 block(kTileSize, kTileSize);
  ForwardKernel<kC><<<st.tiles_x * st.tiles_y, block>>>(params);
  CheckLaunch("ForwardKernel");
}

template <int kC, bool kDeterministic>
void LaunchBackward(const DeviceState& st, const BackwardParams& params) {
  const dim3 block(kTileSize, kTileSize);
  const std::size_t partial_bytes = kDeterministic ? static_cast<std::size_t>(params.partial_entries) *
                                                         kTileWarps * params.stride * sizeof(float)
                                                   : 0;
  if (partial_bytes > static_cast<std::size_t>(kPartialBytes)) {
    Check(cudaFuncSetAttribute(BackwardKernel<kC, kDeterministic>, cudaFuncAttributeMaxDynamicSharedMemorySize,
                               static_cast<int>(partial_bytes)),
          "cudaFuncSetAttribute");
  }
  BackwardKernel<kC, kDeterministic><<<st.tiles_x * st.tiles_y, block, partial_bytes>>>(params);
  CheckLaunch("BackwardKernel");
}

}  // namespace

void Forward(const SurfelArrays& surfels, const PairCamera<float>& camera, int width, int height,
             const OutputRequest& request, const ImagePointers<float>& out, DeviceStatePtr* state) {
  if (*state == nullptr) state->reset(new DeviceState());
  DeviceState& st = **state;
  st.valid = false;
  const int n = surfels.count, channels = surfels.channels;
  st.n = n;
  st.channels = channels;
  st.width = width;
  st.height = height;
  st.tiles_x = (width + kTileSize - 1) / kTileSize;
  st.tiles_y = (height + kTileSize - 1) / kTileSize;
  st.camera = camera;
  st.features = request.features;
  st.distortion = request.distortion;
  const int tiles = st.tiles_x * st.tiles_y;
  const std::size_t un = static_cast<std::size_t>(n);
  const std::size_t npix = static_cast<std::size_t>(width) * height;

  // Surfels.
  Upload(st.means.Reserve<float>(3 * un), surfels.means, 3 * un * sizeof(float));
  Upload(st.quats.Reserve<float>(4 * un), surfels.quats, 4 * un * sizeof(float));
  Upload(st.log_scales.Reserve<float>(2 * un), surfels.log_scales, 2 * un * sizeof(float));
  Upload(st.logits.Reserve<float>(un), surfels.opacity_logits, un * sizeof(float));
  const std::size_t n_feat = request.features ? un * channels : 0;
  Upload(st.surfel_features.Reserve<float>(n_feat), surfels.features, n_feat * sizeof(float));

  // Projection and tile counts, their scan (the entries' offsets, n + 1 with the total last).
  auto* projected = st.projected.Reserve<ProjectedSurfel<float>>(un);
  auto* rects = st.rects.Reserve<DeviceRect>(un);
  int* tile_count = st.tile_count.Reserve<int>(un + 1);
  auto* entry_begin = st.entry_begin.Reserve<long long>(un + 1);
  st.tile_count.Zero((un + 1) * sizeof(int));
  if (n > 0) {
    ProjectKernel<<<Blocks(n), kLinearBlock>>>(n, st.means.Get<float>(), st.quats.Get<float>(),
                                               st.log_scales.Get<float>(), st.logits.Get<float>(), camera, width,
                                               height, projected, rects, tile_count);
    CheckLaunch("ProjectKernel");
  }
  // The running sum is 64-bit (a long long initial value; ExclusiveSum's would be the counts' int), so that a
  // total past 2^31 is seen, not wrapped; the entries themselves are int-indexed (the CPU rasterizer's limit too).
  std::size_t temp_bytes = 0;
  const ::cuda::std::plus<long long> plus;
  Check(cub::DeviceScan::ExclusiveScan(nullptr, temp_bytes, tile_count, entry_begin, plus, 0LL, n + 1),
        "DeviceScan size");
  st.temp.Reserve(std::max<std::size_t>(temp_bytes, 1));  // a null temporary would make CUB only size it
  Check(cub::DeviceScan::ExclusiveScan(st.temp.Get<void>(), temp_bytes, tile_count, entry_begin, plus, 0LL, n + 1),
        "DeviceScan");
  long long total = 0;
  Download(&total, entry_begin + n, sizeof(long long));
  if (total > INT_MAX)
    throw std::runtime_error("splat CUDA rasterizer: more than 2^31 - 1 (surfel, tile) entries");
  const int entries = static_cast<int>(total);
  st.entries = entries;
  const std::size_t ne = static_cast<std::size_t>(entries);

  // Keys in surfel order, the stable sort by (tile, depth), the tile ranges.
  auto* keys_in = st.keys_in.Reserve<std::uint64_t>(ne);
  auto* keys_out = st.keys_out.Reserve<std::uint64_t>(ne);
  int* values_in = st.values_in.Reserve<int>(ne);
  int* entry_surfel = st.entry_surfel.Reserve<int>(ne);
  auto* ranges = st.tile_range.Reserve<int2>(static_cast<std::size_t>(tiles));
  st.tile_range.Zero(static_cast<std::size_t>(tiles) * sizeof(int2));
  if (entries > 0) {
    EmitKeysKernel<<<Blocks(n), kLinearBlock>>>(n, projected, rects, entry_begin, st.tiles_x, keys_in, values_in);
    CheckLaunch("EmitKeysKernel");
    const int end_bit = kTileShift + KeyBits(tiles);
    Check(cub::DeviceRadixSort::SortPairs(nullptr, temp_bytes, keys_in, keys_out, values_in, entry_surfel, entries,
                                          0, end_bit),
          "DeviceRadixSort size");
    st.temp.Reserve(std::max<std::size_t>(temp_bytes, 1));
    Check(cub::DeviceRadixSort::SortPairs(st.temp.Get<void>(), temp_bytes, keys_in, keys_out, values_in,
                                          entry_surfel, entries, 0, end_bit),
          "DeviceRadixSort");
    TileRangeKernel<<<Blocks(entries), kLinearBlock>>>(entries, keys_out, ranges);
    CheckLaunch("TileRangeKernel");
  }

  // Per-pixel state and outputs.
  ForwardParams fp{};
  fp.tiles_x = st.tiles_x;
  fp.width = width;
  fp.height = height;
  fp.channels = channels;
  fp.extras = request.normal || request.distortion || request.median;
  fp.ranges = ranges;
  fp.entry_surfel = entry_surfel;
  fp.projected = projected;
  fp.rects = rects;
  fp.features = request.features ? st.surfel_features.Get<float>() : nullptr;
  fp.final_transmittance = st.final_transmittance.Reserve<float>(npix);
  fp.n_contrib = st.n_contrib.Reserve<int>(npix);
  fp.median_rank = st.median_rank.Reserve<int>(npix);
  if (request.distortion) {
    fp.blended_depth = st.blended_depth.Reserve<float>(npix);
    fp.blended_depth2 = st.blended_depth2.Reserve<float>(npix);
  }
  const std::size_t feat_px = npix * channels;
  if (request.features) {
    fp.out_features = st.out_features.Reserve<float>(feat_px);
    st.out_features.Zero(feat_px * sizeof(float));  // the generic channel count adds into it
  }
  if (request.depth) fp.out_depth = st.out_depth.Reserve<float>(npix);
  if (request.alpha) fp.out_alpha = st.out_alpha.Reserve<float>(npix);
  if (request.normal) fp.out_normal = st.out_normal.Reserve<float>(3 * npix);
  if (request.distortion) fp.out_distortion = st.out_distortion.Reserve<float>(npix);
  if (request.median) fp.out_median = st.out_median.Reserve<float>(npix);
  if (tiles > 0 && npix > 0) {
    if (!request.features)
      LaunchForward<kNoFeatures>(st, fp);
    else if (channels == kSpecialisedChannels)
      LaunchForward<kSpecialisedChannels>(st, fp);
    else
      LaunchForward<kGenericChannels>(st, fp);
  }
  if (request.features && out.features != nullptr)
    Download(out.features, fp.out_features, feat_px * sizeof(float));
  if (request.depth) Download(out.depth, fp.out_depth, npix * sizeof(float));
  if (request.alpha) Download(out.alpha, fp.out_alpha, npix * sizeof(float));
  if (request.normal) Download(out.normal, fp.out_normal, 3 * npix * sizeof(float));
  if (request.distortion) Download(out.distortion, fp.out_distortion, npix * sizeof(float));
  if (request.median) Download(out.median, fp.out_median, npix * sizeof(float));
  Check(cudaDeviceSynchronize(), "forward");
  st.valid = true;
}

void Backward(const DeviceState& st, const ImagePointers<const float>& og, bool deterministic,
              const GradArrays& out) {
  const int n = st.n, channels = st.channels;
  const int stride = kProjectedGradSize + channels;
  const int tiles = st.tiles_x * st.tiles_y;
  const std::size_t un = static_cast<std::size_t>(n);
  const std::size_t npix = static_cast<std::size_t>(st.width) * st.height;
  const std::size_t ne = static_cast<std::size_t>(st.entries);

  // Output gradients to the device (absent planes stay null: zero).
  DeviceBuffer g_features, g_depth, g_alpha, g_normal, g_distortion, g_median;
  const auto upload_plane = [](DeviceBuffer* buf, const float* host, std::size_t count) -> const float* {
    if (host == nullptr) return nullptr;
    float* d = buf->Reserve<float>(count);
    Upload(d, host, count * sizeof(float));
    return d;
  };
  BackwardParams bp{};
  bp.tiles_x = st.tiles_x;
  bp.width = st.width;
  bp.height = st.height;
  bp.channels = channels;
  bp.stride = stride;
  bp.ranges = st.tile_range.Get<int2>();
  bp.entry_surfel = st.entry_surfel.Get<int>();
  bp.projected = st.projected.Get<ProjectedSurfel<float>>();
  bp.rects = st.rects.Get<DeviceRect>();
  bp.features = og.features != nullptr ? st.surfel_features.Get<float>() : nullptr;
  bp.final_transmittance = st.final_transmittance.Get<float>();
  bp.n_contrib = st.n_contrib.Get<int>();
  bp.median_rank = st.median_rank.Get<int>();
  bp.blended_depth = st.distortion ? st.blended_depth.Get<float>() : nullptr;
  bp.blended_depth2 = st.distortion ? st.blended_depth2.Get<float>() : nullptr;
  bp.g_features = upload_plane(&g_features, og.features, npix * channels);
  bp.g_depth = upload_plane(&g_depth, og.depth, npix);
  bp.g_alpha = upload_plane(&g_alpha, og.alpha, npix);
  bp.g_normal = upload_plane(&g_normal, og.normal, 3 * npix);
  bp.g_distortion = upload_plane(&g_distortion, og.distortion, npix);
  bp.g_median = upload_plane(&g_median, og.median, npix);
  const std::size_t record_bytes = static_cast<std::size_t>(stride) * sizeof(float);
  const int partial_entries = static_cast<int>(kPartialBytes / (record_bytes * kTileWarps));
  bp.partial_entries =
      partial_entries < 1 ? 1 : (partial_entries > kMaxPartialEntries ? kMaxPartialEntries : partial_entries);

  DeviceBuffer records, surfel_acc, surfel_entries, keys_sorted, entry_iota, temp;
  float* acc = surfel_acc.Reserve<float>(un * stride);
  surfel_acc.Zero(un * record_bytes);
  if (deterministic) {
    bp.records = records.Reserve<float>(ne * stride);
    records.Zero(ne * record_bytes);
  } else {
    bp.surfel_acc = acc;
  }
  const bool feat = og.features != nullptr;
  if (tiles > 0 && npix > 0 && ne > 0) {
    if (deterministic) {
      if (!feat)
        LaunchBackward<kNoFeatures, true>(st, bp);
      else if (channels == kSpecialisedChannels)
        LaunchBackward<kSpecialisedChannels, true>(st, bp);
      else
        LaunchBackward<kGenericChannels, true>(st, bp);
    } else {
      if (!feat)
        LaunchBackward<kNoFeatures, false>(st, bp);
      else if (channels == kSpecialisedChannels)
        LaunchBackward<kSpecialisedChannels, false>(st, bp);
      else
        LaunchBackward<kGenericChannels, false>(st, bp);
    }
  }
  if (deterministic && ne > 0) {
    // Each surfel's entries in ascending entry order (BinSurfels' surfel_entries): a stable sort of the entry
    // indices 0, 1, ... by their surfel.
    int* iota = entry_iota.Reserve<int>(ne);
    int* sorted_surfel = keys_sorted.Reserve<int>(ne);
    int* by_surfel = surfel_entries.Reserve<int>(ne);
    // At least one bit: a sort over no bits may leave its output unwritten.
    const int surfel_bits = std::max(1, KeyBits(n));
    std::size_t temp_bytes = 0;
    Check(cub::DeviceRadixSort::SortPairs(nullptr, temp_bytes, st.entry_surfel.Get<int>(), sorted_surfel, iota,
                                          by_surfel, st.entries, 0, surfel_bits),
          "DeviceRadixSort size");
    temp.Reserve(std::max<std::size_t>(temp_bytes, 1));
    IotaKernel<<<Blocks(st.entries), kLinearBlock>>>(st.entries, iota);
    CheckLaunch("IotaKernel");
    Check(cub::DeviceRadixSort::SortPairs(temp.Get<void>(), temp_bytes, st.entry_surfel.Get<int>(), sorted_surfel,
                                          iota, by_surfel, st.entries, 0, surfel_bits),
          "DeviceRadixSort");
    ReduceRecordsKernel<<<Blocks(n), kLinearBlock>>>(n, stride, st.entry_begin.Get<long long>(), by_surfel,
                                                     bp.records, acc);
    CheckLaunch("ReduceRecordsKernel");
  }

  // The projection's backward into zeroed gradients, and back to the host.
  DeviceBuffer grads;
  const std::size_t grad_floats = un * (3 + 4 + 2 + 1 + channels + 2);
  float* g = grads.Reserve<float>(grad_floats);
  grads.Zero(grad_floats * sizeof(float));
  float* g_means = g;
  float* g_quats = g_means + 3 * un;
  float* g_log_scales = g_quats + 4 * un;
  float* g_logits = g_log_scales + 2 * un;
  float* g_feats = g_logits + un;
  float* g_x0 = g_feats + un * channels;
  if (n > 0) {
    BackwardProjectionKernel<<<Blocks(n), kLinearBlock>>>(
        n, channels, stride, st.entry_begin.Get<long long>(), acc, st.projected.Get<ProjectedSurfel<float>>(),
        st.quats.Get<float>(), st.log_scales.Get<float>(), st.camera, g_means, g_quats, g_log_scales, g_logits,
        g_feats, g_x0);
    CheckLaunch("BackwardProjectionKernel");
  }
  Download(out.means, g_means, 3 * un * sizeof(float));
  Download(out.quats, g_quats, 4 * un * sizeof(float));
  Download(out.log_scales, g_log_scales, 2 * un * sizeof(float));
  Download(out.opacity_logits, g_logits, un * sizeof(float));
  Download(out.features, g_feats, un * channels * sizeof(float));
  Download(out.grad_x0, g_x0, 2 * un * sizeof(float));
  Download(out.entry_count, st.tile_count.Get<int>(), un * sizeof(int));
  Check(cudaDeviceSynchronize(), "backward");
}

}  // namespace satsplat::splat::cuda_detail
