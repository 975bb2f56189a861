#pragma once
// Internal interface between shading_cuda.cc (g++: Images, checks, Eigen sums) and shading_cuda.cu (nvcc: device
// buffers, the per-pixel kernels of shading_math.h and their launches). Raw pointers (host or device memory) and
// shading_math.h's plain structs only, so both compilers read it.

#include "splat/shading_math.h"

namespace satsplat::splat::cuda_detail {

// The forward on the current device: q (2 planes), D_sun, V and R (3 planes) into planes in host or device
// memory (the inputs likewise: every copy infers its direction).
void ShadeOnDevice(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in,
                   float* sun_pixel, float* sun_altitude_at_pixel, float* visibility, float* rendered);

// The backward on the current device for dL/dR (3 planes) and dL/dV (one plane, or null: zero): dL/dalbedo (3
// planes), dL/dA, dL/dS (sun_width x sun_height) into planes (host or device memory) and the view's sums (host).
// `deterministic`: the scatter into dL/dS adds each texel's terms in pixel order (a stable sort by texel, then one
// sum per texel, the CPU's order and rounding) instead of atomically; the sums are a fixed-order reduction either
// way.
void ShadeBackwardOnDevice(const SunMapCoeffs& map, const ShadeConstants<float>& k, const ShadePlanes& in,
                           const float* sun_pixel, const float* sun_altitude_at_pixel, const float* visibility,
                           const float* grad_rendered, const float* grad_visibility, bool receiver_gradient,
                           bool deterministic, float* grad_albedo, float* grad_altitude, float* grad_sun_altitude,
                           double sums[kShadeSums]);

}  // namespace satsplat::splat::cuda_detail
