// Densification's selection plan and statistics on the device (densify_cuda_kernels.h): densify_kernels.h on the
// CUDA executor (cuda_executor.cuh), host arrays in and out.
#include <cuda_runtime.h>

#include "optim/cuda_executor.cuh"
#include "optim/densify_cuda_kernels.h"
#include "optim/densify_kernels.h"
#include "splat/cuda_array.cuh"

namespace satsplat::optim::cuda_detail {

namespace {

constexpr const char* kWho = "optim CUDA densification";

using splat::cuda_detail::DeviceArray;

}  // namespace

kernels::DensifyPlanCounts DensifyPlanFromHost(long long n, const float* opacity_logits, const float* log_scales,
                                               const double* grad_sum, const int* seen, const DensifyRule& rule,
                                               long long cap, signed char* choice, int* source_of) {
  if (n <= 0) return {};
  const std::size_t count = static_cast<std::size_t>(n);
  DeviceArray<float> logits(opacity_logits, count, kWho), scales(log_scales, 2 * count, kWho);
  DeviceArray<double> sums(grad_sum, count, kWho);
  DeviceArray<int> views(seen, count, kWho);
  DeviceArray<signed char> d_choice(count, kWho);
  DeviceArray<int> flags(3 * count, kWho), sources(2 * count, kWho);
  DeviceArray<long long> positions(3 * count, kWho);
  DeviceExecutor e;
  const kernels::DensifyPlanCounts counts =
      kernels::DensifyPlanOn(e, n, logits.get(), scales.get(), sums.get(), views.get(), rule, cap, d_choice.get(),
                             flags.get(), positions.get(), sources.get());
  d_choice.Download(choice);
  sources.Download(source_of);
  return counts;
}

void AccumulateViewStatsFromHost(long long n, const double* view_sum, const int* view_count, double loss_pixels,
                                 double reference_px, double* sum, int* count) {
  if (n <= 0) return;
  const std::size_t size = static_cast<std::size_t>(n);
  DeviceArray<double> v_sum(view_sum, size, kWho), d_sum(sum, size, kWho);
  DeviceArray<int> v_count(view_count, size, kWho), d_count(count, size, kWho);
  DeviceExecutor e;
  e.Launch(n, kernels::AccumulateViewStats{v_sum.get(), v_count.get(), loss_pixels, reference_px, d_sum.get(),
                                           d_count.get()});
  d_sum.Download(sum);
  d_count.Download(count);
}

}  // namespace satsplat::optim::cuda_detail
