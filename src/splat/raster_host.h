#pragma once
// Host-side pieces that the CPU rasterizer (rasterizer.cc) and the CUDA backend's host code (rasterizer_cuda.cc)
// share: the output images a request allocates, the shape check of the output gradients, and the block size of
// the dL/db sum. Internal to src/splat.

#include <stdexcept>
#include <string>

#include "splat/raster_arrays.h"
#include "splat/rasterizer.h"

namespace satsplat::splat::raster_host {

// Surfels per block of the backward's dL/db sum (blocks summed in order: deterministic on any thread count; the
// CPU and the CUDA backend's host loop add each block in index order, the CUDA executor's BackwardSumsOnDevice as
// a fixed tree: the same on every run, the CPU's to rounding).
inline constexpr int kSumBlock = 4096;

// The outputs `o` requests, as the device rasterizer's flags.
inline OutputRequest OutputRequestOf(const RenderOptions& o) {
  OutputRequest r;
  r.features = o.features;
  r.depth = o.depth;
  r.alpha = o.alpha;
  r.normal = o.normal;
  r.distortion = o.distortion;
  r.median = o.median;
  return r;
}

// The images of `o`'s requested outputs, zero-filled, into *out.
template <typename T>
void AllocateOutputs(const RenderOptions& o, int channels, int h, int w, RenderOutputs<T>* out) {
  if (o.features) out->features = Image<T>(channels, h, w);
  if (o.depth) out->depth = Image<T>(1, h, w);
  if (o.alpha) out->alpha = Image<T>(1, h, w);
  if (o.normal) out->normal = Image<T>(3, h, w);
  if (o.distortion) out->distortion = Image<T>(1, h, w);
  if (o.median) out->median = Image<T>(1, h, w);
}

// std::invalid_argument from `caller` unless the gradient image `g` (output `name`) is empty or channels x h x w.
template <typename T>
void CheckGradShape(const Image<T>& g, int channels, int h, int w, const char* caller, const char* name) {
  if (g.empty()) return;
  if (g.channels != channels || g.height != h || g.width != w) {
    throw std::invalid_argument(std::string(caller) + ": gradient image '" + name + "' is " +
                                std::to_string(g.channels) + "x" + std::to_string(g.height) + "x" +
                                std::to_string(g.width) + ", expected " + std::to_string(channels) + "x" +
                                std::to_string(h) + "x" + std::to_string(w));
  }
}

// std::invalid_argument from `caller` unless the surfel gradient to add to, *g, has the model's `n` surfels of
// `channels` channels.
template <typename T>
void CheckGradTarget(const Surfels<T>& g, int n, int channels, const char* caller) {
  if (g.size() == n && g.channels() == channels) return;
  throw std::invalid_argument(std::string(caller) + ": the gradient to add to has " + std::to_string(g.size()) +
                              " surfels of " + std::to_string(g.channels()) + " channels, the model " +
                              std::to_string(n) + " of " + std::to_string(channels));
}

// CheckGradShape of every output gradient of `og` against a render of `channels` feature channels at w x h.
template <typename T>
void CheckOutputGrads(const OutputGrads<T>& og, int channels, int h, int w, const char* caller) {
  CheckGradShape(og.features, channels, h, w, caller, "features");
  CheckGradShape(og.depth, 1, h, w, caller, "depth");
  CheckGradShape(og.alpha, 1, h, w, caller, "alpha");
  CheckGradShape(og.normal, 3, h, w, caller, "normal");
  CheckGradShape(og.distortion, 1, h, w, caller, "distortion");
  CheckGradShape(og.median, 1, h, w, caller, "median");
}

}  // namespace satsplat::splat::raster_host
