// The per-pixel pass of the satellite image formation on the device (shading_cuda.h): shading_math.h's
// functions, one thread per pixel.
#include <cuda_runtime.h>

#include <algorithm>
#include <climits>
#include <cstddef>
#include <cub/device/device_radix_sort.cuh>
#include <stdexcept>
#include <string>

#include "splat/cuda_array.cuh"
#include "splat/shading_cuda_kernels.h"
#include "splat/shading_math.h"

namespace satsplat::splat::cuda_detail {

namespace {

// Threads per block of the per-pixel kernels; the backward's block reduction keeps kShadeSums doubles per thread
// in shared memory (34 KB at 256).
constexpr int kShadeBlock = 256;

constexpr const char* kWho = "splat CUDA shading";

void Check(cudaError_t err, const char* what) { CheckCuda(err, kWho, what); }

unsigned Blocks(long long items) { return static_cast<unsigned>((items + kShadeBlock - 1) / kShadeBlock); }

template <typename T>
struct Array : DeviceArray<T> {
  explicit Array(std::size_t count) : DeviceArray<T>(count, kWho) {}
};

__global__ void ShadeForwardKernel(SunMapCoeffs map, ShadeConstants<float> k, int w, int h, const float* albedo,
                                   const float* altitude, const float* S, int sw, int sh, float* sun_pixel,
                                   float* d, float* vis, float* rendered) {
  const long long n = static_cast<long long>(w) * h;
  const long long i = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const int row = static_cast<int>(i / w), col = static_cast<int>(i % w);
  const float alb[3] = {albedo[i], albedo[n + i], albedo[2 * n + i]};
  const ShadedPixel<float> p = ShadePixel(map, k, col, row, altitude[i], alb, S, sw, sh);
  sun_pixel[i] = p.qx;
  sun_pixel[n + i] = p.qy;
  d[i] = p.d;
  vis[i] = p.vis;
  for (int c = 0; c < 3; ++c) rendered[c * n + i] = p.rendered[c];
}

// Per pixel: the gradients on the albedo and A, the pixel's sums reduced per block into `partials` (kShadeSums
// per block, a fixed tree order), and dL/dD_sun scattered into dL/dS: atomically, or (deterministic) as four
// (texel, value) entries per pixel in pixel order, a lit pixel's keys the sentinel `no_texel`.
__global__ void ShadeBackwardKernel(SunMapCoeffs map, ShadeConstants<float> k, int w, int h, const float* albedo,
                                    const float* altitude, const float* S, int sw, int sh, const float* sun_pixel,
                                    const float* d, const float* vis, const float* grad_rendered,
                                    const float* grad_vis, bool receiver_gradient, float* grad_albedo,
                                    float* grad_altitude, float* grad_sun, int* entry_texel, float* entry_value,
                                    int no_texel, double* partials) {
  __shared__ double sums[kShadeSums][kShadeBlock];
  const long long n = static_cast<long long>(w) * h;
  const long long i = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  const int t = threadIdx.x;
  for (int j = 0; j < kShadeSums; ++j) sums[j][t] = 0.0;
  if (i < n) {
    const float alb[3] = {albedo[i], albedo[n + i], albedo[2 * n + i]};
    const float gr[3] = {grad_rendered[i], grad_rendered[n + i], grad_rendered[2 * n + i]};
    const float qx = sun_pixel[i], qy = sun_pixel[n + i];
    const ShadedPixelGrad<float> g =
        ShadePixelBackward(map, k, altitude[i], vis[i], d[i], qx, qy, alb, gr,
                           grad_vis != nullptr ? grad_vis[i] : 0.0f, S, sw, sh, receiver_gradient);
    for (int c = 0; c < 3; ++c) grad_albedo[c * n + i] = g.albedo[c];
    grad_altitude[i] = g.a;
    for (int j = 0; j < 9; ++j) sums[j][t] = g.gain[j];
    for (int j = 0; j < 3; ++j) sums[9 + j][t] = g.bias[j], sums[12 + j][t] = g.ambient[j];
    sums[15][t] = g.q[0];
    sums[16][t] = g.q[1];
    int index[4];
    float weight[4];
    const bool shadowed = g.d != 0.0f;
    if (shadowed) BilinearWeights(BilinearTapAt(qx, qy, sw, sh), sw, index, weight);
    for (int j = 0; j < 4; ++j) {
      if (entry_texel != nullptr) {
        entry_texel[4 * i + j] = shadowed ? index[j] : no_texel;
        entry_value[4 * i + j] = shadowed ? g.d * weight[j] : 0.0f;
      } else if (shadowed) {
        atomicAdd(&grad_sun[index[j]], g.d * weight[j]);
      }
    }
  }
  __syncthreads();
  for (int stride = kShadeBlock / 2; stride > 0; stride /= 2) {
    if (t < stride) {
      for (int j = 0; j < kShadeSums; ++j) sums[j][t] += sums[j][t + stride];
    }
    __syncthreads();
  }
  if (t < kShadeSums) partials[static_cast<long long>(blockIdx.x) * kShadeSums + t] = sums[t][0];
}

// One thread per sum: the blocks' partial sums in block order.
__global__ void SumPartialsKernel(const double* partials, int blocks, double* out) {
  const int j = threadIdx.x;
  if (j >= kShadeSums) return;
  double s = 0.0;
  for (int b = 0; b < blocks; ++b) s += partials[static_cast<long long>(b) * kShadeSums + j];
  out[j] = s;
}

// Over the entries sorted by texel (stably: pixel order within a texel): the first entry of each texel's run
// sums the run in order, from zero, as the CPU's scatter does.
__global__ void SumTexelRunsKernel(const int* texel, const float* value, long long entries, int no_texel,
                                   float* grad_sun) {
  const long long e = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  if (e >= entries) return;
  const int key = texel[e];
  if (key == no_texel || (e > 0 && texel[e - 1] == key)) return;
  float s = 0.0f;
  for (long long f = e; f < entries && texel[f] == key; ++f) s += value[f];
  grad_sun[key] = s;
}

// The texels of the sun image are int indices (shading_math.h, and the sort's keys with one sentinel past them).
void CheckTexelIndices(std::size_t sun_texels) {
  if (sun_texels >= static_cast<std::size_t>(INT_MAX)) {
    throw std::invalid_argument("splat CUDA shading: the sun view is too large for int texel indices");
  }
}

int BitsFor(int value) {
  int bits = 1;
  while (bits < 31 && (1 << bits) <= value) ++bits;
  return bits;
}

}  // namespace

void ShadeOnDevice(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in,
                   float* sun_pixel, float* sun_altitude_at_pixel, float* visibility, float* rendered) {
  const std::size_t n = static_cast<std::size_t>(in.width) * in.height;
  const std::size_t ns = static_cast<std::size_t>(in.sun_width) * in.sun_height;
  CheckTexelIndices(ns);
  Array<float> albedo(3 * n), altitude(n), S(ns), q(2 * n), d(n), vis(n), r(3 * n);
  albedo.Upload(in.albedo);
  altitude.Upload(in.altitude);
  S.Upload(in.sun_altitude);
  ShadeForwardKernel<<<Blocks(static_cast<long long>(n)), kShadeBlock>>>(
      map, k, in.width, in.height, albedo.get(), altitude.get(), S.get(), in.sun_width, in.sun_height, q.get(),
      d.get(), vis.get(), r.get());
  Check(cudaGetLastError(), "ShadeForwardKernel");
  q.Download(sun_pixel);
  d.Download(sun_altitude_at_pixel);
  vis.Download(visibility);
  r.Download(rendered);
}

void ShadeBackwardOnDevice(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in,
                           const float* sun_pixel, const float* sun_altitude_at_pixel, const float* visibility,
                           const float* grad_rendered, const float* grad_visibility, bool receiver_gradient,
                           bool deterministic, float* grad_albedo, float* grad_altitude, float* grad_sun_altitude,
                           double sums[kShadeSums]) {
  const std::size_t n = static_cast<std::size_t>(in.width) * in.height;
  const std::size_t ns = static_cast<std::size_t>(in.sun_width) * in.sun_height;
  CheckTexelIndices(ns);
  const unsigned blocks = Blocks(static_cast<long long>(n));
  Array<float> albedo(3 * n), altitude(n), S(ns), q(2 * n), d(n), vis(n), gr(3 * n);
  Array<float> gv(grad_visibility != nullptr ? n : 0);
  Array<float> g_albedo(3 * n), g_altitude(n), g_sun(ns);
  Array<double> partials(static_cast<std::size_t>(blocks) * kShadeSums), total(kShadeSums);
  albedo.Upload(in.albedo);
  altitude.Upload(in.altitude);
  S.Upload(in.sun_altitude);
  q.Upload(sun_pixel);
  d.Upload(sun_altitude_at_pixel);
  vis.Upload(visibility);
  gr.Upload(grad_rendered);
  if (grad_visibility != nullptr) gv.Upload(grad_visibility);
  g_sun.Zero();
  const std::size_t entries = deterministic ? 4 * n : 0;
  Array<int> texel(entries), texel_sorted(entries);
  Array<float> value(entries), value_sorted(entries);
  const int no_texel = static_cast<int>(ns);
  ShadeBackwardKernel<<<blocks, kShadeBlock>>>(
      map, k, in.width, in.height, albedo.get(), altitude.get(), S.get(), in.sun_width, in.sun_height, q.get(),
      d.get(), vis.get(), gr.get(), grad_visibility != nullptr ? gv.get() : nullptr, receiver_gradient,
      g_albedo.get(), g_altitude.get(), g_sun.get(), deterministic ? texel.get() : nullptr,
      deterministic ? value.get() : nullptr, no_texel, partials.get());
  Check(cudaGetLastError(), "ShadeBackwardKernel");
  SumPartialsKernel<<<1, 32>>>(partials.get(), static_cast<int>(blocks), total.get());
  Check(cudaGetLastError(), "SumPartialsKernel");
  if (deterministic) {
    // LSD radix sort: stable, so each texel's entries stay in pixel order (and y0x0 .. y1x1 within a pixel).
    const int end_bit = BitsFor(no_texel);
    std::size_t temp_bytes = 0;
    Check(cub::DeviceRadixSort::SortPairs(nullptr, temp_bytes, texel.get(), texel_sorted.get(), value.get(),
                                          value_sorted.get(), static_cast<long long>(entries), 0, end_bit),
          "cub::DeviceRadixSort::SortPairs (size)");
    Array<unsigned char> temp(std::max<std::size_t>(temp_bytes, 1));  // a null temp only asks the size
    Check(cub::DeviceRadixSort::SortPairs(temp.get(), temp_bytes, texel.get(), texel_sorted.get(), value.get(),
                                          value_sorted.get(), static_cast<long long>(entries), 0, end_bit),
          "cub::DeviceRadixSort::SortPairs");
    SumTexelRunsKernel<<<Blocks(static_cast<long long>(entries)), kShadeBlock>>>(
        texel_sorted.get(), value_sorted.get(), static_cast<long long>(entries), no_texel, g_sun.get());
    Check(cudaGetLastError(), "SumTexelRunsKernel");
  }
  g_albedo.Download(grad_albedo);
  g_altitude.Download(grad_altitude);
  g_sun.Download(grad_sun_altitude);
  total.Download(sums);
}

}  // namespace satsplat::splat::cuda_detail
