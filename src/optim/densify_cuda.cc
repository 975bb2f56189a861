#include "optim/densify_cuda.h"

#include <cmath>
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

void DensifyCuda(int device, const splat::DensifyStats& stats, const DensifyOptions& options, long long cap,
                 Rng* rng, splat::Surfels<float>* surfels, const std::vector<SurfelMoments>& moments) {
  splat::Surfels<float>& s = *surfels;
  const std::size_t n = std::size_t(s.size());
  CheckStats("DensifyCuda", stats, n);
  if (n == 0) return;
  splat::cuda_detail::SelectDevice(device);
  std::vector<signed char> choice(n);
  std::vector<int> sources(2 * n);
  const kernels::DensifyPlanCounts counts = cuda_detail::DensifyPlanFromHost(
      static_cast<long long>(n), s.opacity_logits.data(), s.log_scales.data(), stats.grad2d_norm_sum.data(),
      stats.visible_count.data(), DensifyRuleOf(options), cap, choice.data(), sources.data());
  std::vector<double> draws;
  for (long long k = 0; k < 4 * counts.split; ++k) draws.push_back(rng->Normal(0, 1));
  splat::Surfels<float> next;
  next.Resize(int(counts.rows()), s.channels());
  const auto host = [](splat::Surfels<float>& x) {
    return cuda_detail::HostSurfels{x.means_in_tile.data(),  x.quats.data(),    x.log_scales.data(),
                                    x.opacity_logits.data(), x.features.data(), x.channels()};
  };
  cuda_detail::ApplyDensifyPlanFromHost(static_cast<long long>(n), host(s), choice.data(), sources.data(),
                                        draws.data(), counts, float(std::log(options.split_scale_divisor)),
                                        host(next));
  for (const SurfelMoments& m : moments) {
    for (std::vector<double>* v : {&m.group->m, &m.group->v}) {
      if (v->empty()) continue;
      std::vector<double> out(std::size_t(counts.rows()) * std::size_t(m.width));
      cuda_detail::ApplyDensifyMomentsFromHost(static_cast<long long>(n), v->data(), sources.data(), counts.rows(),
                                               counts.kept, m.width, out.data());
      *v = std::move(out);
    }
  }
  s = std::move(next);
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
