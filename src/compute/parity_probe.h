#pragma once
// The parity probe: a device backend renders a small fixed scene (every output, both depth measures) and its
// backward, and must agree with the CPU rasterizer within kProbeOutputTolerance and kProbeGradTolerance (relative
// to the largest value), before a run trusts it (compute.backend = auto falls back to the CPU, cuda refuses to
// start). Milliseconds; the full parity suite is tests/splat/rasterizer_cuda_test.cc.

#include <string>

#include "splat/backend.h"

namespace satsplat::compute {

// Relative max errors a backend may show against the CPU rasterizer: float sums in another order (the device's
// atomics and warp reductions) move outputs by ~1e-6 and gradients by ~1e-5 of their largest value.
inline constexpr double kProbeOutputTolerance = 1e-4;
inline constexpr double kProbeGradTolerance = 1e-3;

struct ProbeResult {
  bool passed = false;
  double output_error = 0;  // worst relative max error over the outputs
  double grad_error = 0;    // worst relative max error over the gradients (and dL/db)
  std::string failure;      // what disagreed, or the exception's message; empty when passed
};

// Renders the probe scene on `backend` and on the CPU and compares. Never throws: a backend that throws fails.
ProbeResult ProbeParity(const splat::RasterBackend& backend);

}  // namespace satsplat::compute
