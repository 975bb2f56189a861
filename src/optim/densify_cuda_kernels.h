#pragma once
// Internal interface between densify_cuda.cc (g++: Surfels, DensifyStats) and densify_cuda.cu (nvcc: the CUDA
// executor of densify_kernels.h). Raw pointers only, so both compilers read it.

#include "optim/densify_kernels.h"

namespace satsplat::optim::cuda_detail {

// DensifyPlanOn on the current device on device buffers (the resident step's): choice n, flags 3 n, positions
// 3 n, source_of 2 n.
kernels::DensifyPlanCounts DensifyPlanOnDevice(long long n, const float* opacity_logits, const float* log_scales,
                                               const double* grad_sum, const int* seen, const DensifyRule& rule,
                                               long long cap, signed char* choice, int* flags,
                                               long long* positions, int* source_of);

// DensifyPlanOn on the current device for n surfels given as host arrays (log_scales n x 2, row-major): the choice
// after the cap per surfel into choice (n) and the next array's sources into source_of (at least 2 n).
kernels::DensifyPlanCounts DensifyPlanFromHost(long long n, const float* opacity_logits, const float* log_scales,
                                               const double* grad_sum, const int* seen, const DensifyRule& rule,
                                               long long cap, signed char* choice, int* source_of);

// ApplyDensifyPlan on the current device: the next `rows` surfels (host arrays, splat::Surfels' layout: means 3,
// quats 4, log_scales 2, opacity 1, features `channels` per row) from the n surfels `in`, the plan (choice n,
// source_of rows) and the split draws (4 per split surfel).
struct HostSurfels {
  float* means;
  float* quats;
  float* log_scales;
  float* opacity_logits;
  float* features;
  int channels;
};
void ApplyDensifyPlanFromHost(long long n, const HostSurfels& in, const signed char* choice, const int* source_of,
                              const double* draws, const kernels::DensifyPlanCounts& counts, float log_divisor,
                              const HostSurfels& out);
// ApplyDensifyMoments on the current device: `rows` x width moments from n x width.
void ApplyDensifyMomentsFromHost(long long n, const double* in, const int* source_of, long long rows,
                                 long long kept, int width, double* out);

// AccumulateViewStats on the current device over n surfels (host arrays; sum and count updated in place).
void AccumulateViewStatsFromHost(long long n, const double* view_sum, const int* view_count, double loss_pixels,
                                 double reference_px, double* sum, int* count);

}  // namespace satsplat::optim::cuda_detail
