#include "splat/backend.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "splat/pair_math.h"

namespace satsplat::splat {
namespace {

class Cpu final : public RasterBackend {
 public:
  std::string name() const override { return "cpu"; }
  bool on_device() const override { return false; }
  RenderOutputs<float> Render(const Surfels<float>& surfels, const AffineCamera& camera,
                              const RenderOptions& options, RenderState<float>* state) const override {
    return RenderCpu(surfels, camera, options, state);
  }
  void BackwardAdd(const Surfels<float>& surfels, const AffineCamera& camera, const RenderOptions& options,
                   const RenderState<float>& state, const OutputGrads<float>& output_grads,
                   Surfels<float>* grad_surfels, Eigen::Vector2d* grad_b, DensifyStats* stats) const override {
    RenderBackwardAddCpu(surfels, camera, options, state, output_grads, grad_surfels, grad_b, stats);
  }
};

constexpr std::size_t kFloat = sizeof(float), kInt = sizeof(int), kKey = sizeof(std::uint64_t),
                      kOffset = sizeof(long long);

// CUB's scratch for a radix sort of `items` (key, value) pairs of `pair_bytes` through separate input and output
// arrays (DeviceRadixSort::SortPairs without DoubleBuffer): a spare copy of keys and values, a look-back record
// of at most a byte per item (1 KiB per tile of >= 1,024 items), and the per-pass bins and alignment, bounded by
// kCubFixedScratchBytes.
constexpr std::size_t kCubFixedScratchBytes = 64 << 10;
std::size_t CubScratchBound(std::size_t items, std::size_t pair_bytes) {
  return items * (pair_bytes + 1) + kCubFixedScratchBytes;
}

}  // namespace

const RasterBackend& CpuBackend() {
  static const Cpu cpu;
  return cpu;
}

RenderMemoryPlan PlanRenderMemory(int surfels, int channels, int width, int height, double entries_per_surfel,
                                  bool deterministic) {
  const auto n = static_cast<std::size_t>(std::max(surfels, 0));
  const auto c = static_cast<std::size_t>(std::max(channels, 0));
  const auto px = static_cast<std::size_t>(std::max(width, 0)) * static_cast<std::size_t>(std::max(height, 0));
  const auto e = static_cast<std::size_t>(std::ceil(std::max(entries_per_surfel, 0.0) * double(n)));
  const std::size_t tiles = static_cast<std::size_t>((std::max(width, 0) + kTileSize - 1) / kTileSize) *
                            static_cast<std::size_t>((std::max(height, 0) + kTileSize - 1) / kTileSize);
  const std::size_t stride = static_cast<std::size_t>(kProjectedGradSize) + c;
  RenderMemoryPlan plan;
  // Surfels (means 3, quats 4, log-scales 2, logit 1, features C), projection, pixel rect (4 ints), tile counts
  // (int) and their 64-bit offsets (n + 1 each).
  plan.forward_bytes +=
      n * ((10 + c) * kFloat + sizeof(ProjectedSurfel<float>) + 4 * kInt + kInt + kOffset) + kInt + kOffset;
  // Sort keys in and out, values in and out (the entries' surfels), and the one scratch of the scan and the sort.
  plan.forward_bytes += e * (2 * kKey + 2 * kInt) + CubScratchBound(e, kKey + kInt) + n;
  plan.forward_bytes += tiles * 2 * kInt;
  // Per pixel: final transmittance, contributor count, median rank, W1 and W2, every output plane (C + 7).
  plan.forward_bytes += px * (kFloat + 2 * kInt + 2 * kFloat + (c + 7) * kFloat);
  // Backward: the output gradients (C + 7 planes), the per-surfel sums, the per-entry records (deterministic)
  // and their per-surfel sort (iota, keys, values, scratch), the gradients with dL/dx0 (12 + C per surfel).
  plan.backward_bytes += px * (c + 7) * kFloat;
  plan.backward_bytes += n * stride * kFloat;
  if (deterministic) plan.backward_bytes += e * (stride * kFloat + 3 * kInt) + CubScratchBound(e, 2 * kInt);
  plan.backward_bytes += n * (12 + c) * kFloat;
  return plan;
}

}  // namespace satsplat::splat
