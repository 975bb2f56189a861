#pragma once
// The per-pixel pass of the satellite image formation (shading.h) on a CUDA device: one thread per pixel running
// shading_math.h's functions, the backward's dL/dS scatter atomic or, in deterministic mode, in the CPU's pixel
// order, the view's sums by a fixed-order reduction. Host images in and out: the kernels are those a
// device-resident image formation launches on the renders' device buffers; this entry point is their parity
// check against ShadeCpu and ShadeBackwardCpu (float). No CUDA type here: compiles without nvcc.

#include "splat/shading.h"

namespace satsplat::splat {

// ShadeCpu on device `device` (0 .. CudaDeviceCount() - 1). std::invalid_argument on inconsistent inputs (as
// ShadeCpu), std::runtime_error on a device failure.
Shaded<float> ShadeCuda(int device, const SunMapCoeffs& map, const ShadeConstants<float>& k,
                        const ShadeInputs<float>& in);

// ShadeBackwardCpu on device `device`; `deterministic` as RenderOptions::deterministic (the CPU's order for
// dL/dS).
ShadeGrads<float> ShadeBackwardCuda(int device, const SunMapCoeffs& map, const ShadeConstants<float>& k,
                                    const ShadeInputs<float>& in, const ShadedView<float>& shaded,
                                    const Image<float>& grad_rendered, const Image<float>& grad_visibility,
                                    bool receiver_gradient, bool deterministic, int albedo_channels = 3);

}  // namespace satsplat::splat
