#include "optim/densify.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "optim/model.h"

namespace satsplat::optim {
namespace {

using Surf = splat::Surfels<float>;

}  // namespace

splat::DensifyStats* GradientDensify::BeforeBackward(int surfels) {
  if (int(stats_.visible_count.size()) != surfels) stats_.Reset(surfels);
  view_stats_.Reset(surfels);
  return &view_stats_;
}

void GradientDensify::AfterBackward(const BackwardInfo& info) {
  for (std::size_t i = 0; i < view_stats_.visible_count.size(); ++i) {
    if (view_stats_.visible_count[i] == 0) continue;
    stats_.grad2d_norm_sum[i] +=
        ReferenceNdcGrad(view_stats_.grad2d_norm_sum[i], info.loss_pixels, opt_.reference_image_px);
    stats_.visible_count[i] += 1;
  }
}

void GradientDensify::StepEnd(int iteration, const DensifyTarget& target) {
  if (iteration % opt_.every != 0) return;
  if (iteration >= opt_.start && iteration <= opt_.stop && !target.last_iteration) {
    Densify(target);
  } else {
    stats_.Reset(target.surfels->size());  // statistics cover one interval, so checkpoints there resume exactly
  }
}

DensifyRule DensifyRuleOf(const DensifyOptions& o) {
  // alpha < prune_opacity <=> logit < Logit(prune_opacity) (sigmoid is increasing); exp(s) > m <=> s > log(m).
  return {Logit(o.prune_opacity), o.grad_threshold, std::log(o.split_scale_m)};
}

DensifySelection SelectForDensify(const splat::Surfels<float>& s, const splat::DensifyStats& stats,
                                  const DensifyOptions& options, long long cap) {
  const DensifyRule rule = DensifyRuleOf(options);
  const long long n = s.size();
  DensifySelection out;
  long long candidates = 0;
  for (int i = 0; i < s.size(); ++i) {
    const DensifyChoice c =
        DensifyCandidate(s.opacity_logits(i), s.log_scales(i, 0), s.log_scales(i, 1),
                         stats.grad2d_norm_sum[std::size_t(i)], stats.visible_count[std::size_t(i)], rule);
    const DensifyChoice d = DensifyWithCap(c, candidates, n, cap);
    candidates += IsGrowthCandidate(c);
    if (d == DensifyChoice::kSplit) out.split.push_back(i);
    if (d == DensifyChoice::kClone) out.clone.push_back(i);
    if (d == DensifyChoice::kClone || d == DensifyChoice::kKeep) out.keep.push_back(i);
  }
  return out;
}

void GradientDensify::Densify(const DensifyTarget& target) {
  Surf& s = *target.surfels;
  Rng& rng = *target.rng;
  const int n = s.size();
  const DensifySelection sel =
      SelectForDensify(s, stats_, opt_, static_cast<long long>(opt_.max_growth * target.initial_surfels));
  const std::vector<int>& keep = sel.keep;
  const std::vector<int>& clone = sel.clone;
  const std::vector<int>& split = sel.split;
  Surf added(0, s.channels());
  if (!clone.empty()) {
    Surf copies = SelectSurfels(s, clone);
    for (int k = 0; k < copies.size(); ++k) copies.opacity_logits(k) = PairLogit(copies.opacity_logits(k));
    AppendSurfels(copies, &added);
  }
  if (!split.empty()) {
    Surf children = SelectSurfels(s, split);
    Surf second = children;
    for (int k = 0; k < children.size(); ++k) {
      const float logit = PairLogit(children.opacity_logits(k));
      const float quat[4] = {children.quats(k, 0), children.quats(k, 1), children.quats(k, 2),
                             children.quats(k, 3)};
      const float log_scales[2] = {children.log_scales(k, 0), children.log_scales(k, 1)};
      for (Surf* out : {&children, &second}) {
        // Offset along the second tangent axis drawn first: the order is part of every run's reproducible
        // sequence.
        const double v = rng.Normal(0, 1), u = rng.Normal(0, 1);
        float offset[3];
        SplitOffset(quat, log_scales, u, v, offset);
        for (int j = 0; j < 3; ++j) out->means_in_tile(k, j) += offset[j];
        out->log_scales.row(k).array() -= float(std::log(opt_.split_scale_divisor));
        out->opacity_logits(k) = logit;
      }
    }
    AppendSurfels(children, &added);
    AppendSurfels(second, &added);
  }
  // Clone originals keep their place with the reduced opacity of the pair.
  Surf next = SelectSurfels(s, keep);
  {
    std::vector<char> cloned(std::size_t(n), 0);
    for (int i : clone) cloned[std::size_t(i)] = 1;
    for (std::size_t k = 0; k < keep.size(); ++k) {
      if (cloned[std::size_t(keep[k])]) next.opacity_logits(int(k)) = PairLogit(next.opacity_logits(int(k)));
    }
  }
  AppendSurfels(added, &next);
  for (const SurfelMoments& m : target.moments) {
    m.group->Select(keep, m.width);
    m.group->AppendZeros(added.size(), m.width);
  }
  s = std::move(next);
  stats_.Reset(s.size());
}

std::unique_ptr<DensifyStrategy> DefaultDensifyStrategy(const OptimiseOptions& options) {
  if (!options.densify) return nullptr;
  return std::make_unique<GradientDensify>(options.densification);
}

}  // namespace satsplat::optim
