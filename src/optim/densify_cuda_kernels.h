#pragma once
// Internal interface between densify_cuda.cc (g++: Surfels, DensifyStats) and densify_cuda.cu (nvcc: the CUDA
// executor of densify_kernels.h). Raw host pointers only, so both compilers read it.

#include "optim/densify_kernels.h"

namespace satsplat::optim::cuda_detail {

// DensifyPlanOn on the current device for n surfels given as host arrays (log_scales n x 2, row-major): the choice
// after the cap per surfel into choice (n) and the next array's sources into source_of (at least 2 n).
kernels::DensifyPlanCounts DensifyPlanFromHost(long long n, const float* opacity_logits, const float* log_scales,
                                               const double* grad_sum, const int* seen, const DensifyRule& rule,
                                               long long cap, signed char* choice, int* source_of);

// AccumulateViewStats on the current device over n surfels (host arrays; sum and count updated in place).
void AccumulateViewStatsFromHost(long long n, const double* view_sum, const int* view_count, double loss_pixels,
                                 double reference_px, double* sum, int* count);

}  // namespace satsplat::optim::cuda_detail
