#pragma once
// The Adam step (adam.h's AdamKernel for float parameters) on a CUDA device: one thread per element running
// adam_math.h's AdamElement, in double like the CPU's, so that the results are the CPU's to the bit (IEEE
// double add, multiply, divide and square root; no fused multiply-adds). Host arrays in and out: the kernel is
// the one a device-resident training step launches on its parameter buffers; this entry point is its parity
// check. No CUDA type here: compiles without nvcc.

#include <cstddef>

#include "optim/adam_math.h"

namespace satsplat::optim {

// AdamKernel on device `device` over `n` values in rows of `width` (active == nullptr: every row; else only the
// rows r with active[r] != 0 take the step), `k` from AdamConstantsOf. std::runtime_error on a device failure.
void AdamKernelCuda(int device, float* param, const float* grad, double* m, double* v, std::size_t n, int width,
                    const char* active, const AdamStepConstants& k);

}  // namespace satsplat::optim
