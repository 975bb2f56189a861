// Densification's selection plan and statistics on the device (densify_cuda_kernels.h): densify_kernels.h on the
// CUDA executor (cuda_executor.cuh), host arrays in and out.
#include <cuda_runtime.h>

#include "optim/densify_cuda_kernels.h"
#include "optim/densify_kernels.h"
#include "splat/cuda_array.cuh"
#include "splat/cuda_executor.cuh"

namespace satsplat::optim::cuda_detail {

namespace {

constexpr const char* kWho = "optim CUDA densification";

using splat::cuda_detail::DeviceArray;
using splat::cuda_detail::DeviceExecutor;

}  // namespace

kernels::DensifyPlanCounts DensifyPlanOnDevice(long long n, const float* opacity_logits, const float* log_scales,
                                               const double* grad_sum, const int* seen, const DensifyRule& rule,
                                               long long cap, signed char* choice, int* flags,
                                               long long* positions, int* source_of) {
  DeviceExecutor e;
  return kernels::DensifyPlanOn(e, n, opacity_logits, log_scales, grad_sum, seen, rule, cap, choice, flags,
                                positions, source_of);
}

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

void ApplyDensifyPlanFromHost(long long n, const HostSurfels& in, const signed char* choice, const int* source_of,
                              const double* draws, const kernels::DensifyPlanCounts& counts, float log_divisor,
                              const HostSurfels& out) {
  const long long rows = counts.rows();
  if (n <= 0 || rows <= 0) return;
  const std::size_t a = static_cast<std::size_t>(n), b = static_cast<std::size_t>(rows);
  const std::size_t c = static_cast<std::size_t>(in.channels);
  DeviceArray<float> means(in.means, 3 * a, kWho), quats(in.quats, 4 * a, kWho),
      scales(in.log_scales, 2 * a, kWho), logits(in.opacity_logits, a, kWho), features(in.features, c * a, kWho);
  DeviceArray<float> o_means(3 * b, kWho), o_quats(4 * b, kWho), o_scales(2 * b, kWho), o_logits(b, kWho),
      o_features(c * b, kWho);
  DeviceArray<signed char> d_choice(choice, a, kWho);
  DeviceArray<int> d_sources(source_of, b, kWho);
  DeviceArray<double> d_draws(draws, static_cast<std::size_t>(4 * counts.split), kWho);
  const kernels::SurfelArrays d_in{means.get(),  quats.get(),    scales.get(),
                                   logits.get(), features.get(), in.channels};
  const kernels::SurfelArrays d_out{o_means.get(),  o_quats.get(),    o_scales.get(),
                                    o_logits.get(), o_features.get(), in.channels};
  DeviceExecutor e;
  e.Launch(rows, kernels::ApplyDensifyPlan{d_in, d_out, d_choice.get(), d_sources.get(), d_draws.get(),
                                           counts.kept, counts.cloned, counts.split, log_divisor});
  o_means.Download(out.means);
  o_quats.Download(out.quats);
  o_scales.Download(out.log_scales);
  o_logits.Download(out.opacity_logits);
  o_features.Download(out.features);
}

void ApplyDensifyMomentsFromHost(long long n, const double* in, const int* source_of, long long rows,
                                 long long kept, int width, double* out) {
  if (n <= 0 || rows <= 0 || width <= 0) return;
  const std::size_t w = static_cast<std::size_t>(width);
  DeviceArray<double> d_in(in, static_cast<std::size_t>(n) * w, kWho),
      d_out(static_cast<std::size_t>(rows) * w, kWho);
  DeviceArray<int> d_sources(source_of, static_cast<std::size_t>(rows), kWho);
  DeviceExecutor e;
  e.Launch(rows * width, kernels::ApplyDensifyMoments{d_in.get(), d_out.get(), d_sources.get(), kept, width});
  d_out.Download(out);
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
