#include "optim/densify_cuda.h"

#include <stdexcept>
#include <string>

#include "optim/densify_cuda_kernels.h"
#include "splat/rasterizer_cuda_kernels.h"

namespace satsplat::optim {

namespace {

void CheckStats(const char* function, const splat::DensifyStats& stats, std::size_t n) {
  if (stats.grad2d_norm_sum.size() != n || stats.visible_count.size() != n) {
    throw std::invalid_argument(std::string("optim::") + function + ": statistics of " +
                                std::to_string(stats.visible_count.size()) + " surfels for " + std::to_string(n));
  }
}

}  // namespace

DensifySelection SelectForDensifyCuda(int device, const splat::Surfels<float>& surfels,
                                      const splat::DensifyStats& stats, const DensifyOptions& options,
                                      long long cap, std::vector<int>* source_of) {
  const std::size_t n = std::size_t(surfels.size());
  CheckStats("SelectForDensifyCuda", stats, n);
  DensifySelection out;
  if (n == 0) {
    if (source_of != nullptr) source_of->clear();
    return out;
  }
  splat::cuda_detail::SelectDevice(device);
  std::vector<signed char> choice(n);
  std::vector<int> sources(2 * n);
  const kernels::DensifyPlanCounts counts = cuda_detail::DensifyPlanFromHost(
      static_cast<long long>(n), surfels.opacity_logits.data(), surfels.log_scales.data(),
      stats.grad2d_norm_sum.data(), stats.visible_count.data(), DensifyRuleOf(options), cap, choice.data(),
      sources.data());
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<DensifyChoice>(choice[i]);
    if (c == DensifyChoice::kSplit) out.split.push_back(int(i));
    if (c == DensifyChoice::kClone) out.clone.push_back(int(i));
    if (c == DensifyChoice::kClone || c == DensifyChoice::kKeep) out.keep.push_back(int(i));
  }
  if (source_of != nullptr) source_of->assign(sources.begin(), sources.begin() + counts.rows());
  return out;
}

void AccumulateViewStatsCuda(int device, const splat::DensifyStats& view, double loss_pixels, double reference_px,
                             splat::DensifyStats* interval) {
  CheckStats("AccumulateViewStatsCuda", view, interval->visible_count.size());
  CheckStats("AccumulateViewStatsCuda", *interval, view.visible_count.size());
  if (view.visible_count.empty()) return;
  splat::cuda_detail::SelectDevice(device);
  cuda_detail::AccumulateViewStatsFromHost(
      static_cast<long long>(view.visible_count.size()), view.grad2d_norm_sum.data(), view.visible_count.data(),
      loss_pixels, reference_px, interval->grad2d_norm_sum.data(), interval->visible_count.data());
}

}  // namespace satsplat::optim
