#pragma once
// Densification's per-surfel work on a device (densify.h, GradientDensify), written once over an executor as the
// losses' kernels are (loss_kernels.h: the interface, Launch; and here ExclusiveScan(const int* in, long long*
// out, long long n), the exclusive prefix sums, and Read(const T* p), one value back to the host): the statistics'
// accumulation after a view's backward and the selection's plan, which surfels are pruned, kept, cloned or split
// and where each row of the next surfel array comes from. A host executor runs the same code in the tests against
// SelectForDensify. No CUDA type here: g++ and nvcc both read it.

#include "optim/densify_math.h"

namespace satsplat::optim::kernels {

// GradientDensify::AfterBackward per surfel: the view's statistic of each surfel it saw added to the interval's.
struct AccumulateViewStats {
  const double* view_sum;
  const int* view_count;
  double loss_pixels, reference_px;
  double* sum;
  int* count;
  SATSPLAT_HD void operator()(long long i) const {
    if (view_count[i] == 0) return;
    sum[i] += ReferenceNdcGrad(view_sum[i], loss_pixels, reference_px);
    count[i] += 1;
  }
};

// The choice before the cap, and whether it is a growth candidate (flags).
struct DensifyCandidates {
  const float* opacity_logits;
  const float* log_scales;  // n x 2, row-major (splat::Surfels)
  const double* grad_sum;
  const int* seen;
  DensifyRule rule;
  signed char* choice;
  int* candidate;
  SATSPLAT_HD void operator()(long long i) const {
    const DensifyChoice c =
        DensifyCandidate(opacity_logits[i], log_scales[2 * i], log_scales[2 * i + 1], grad_sum[i], seen[i], rule);
    choice[i] = static_cast<signed char>(c);
    candidate[i] = IsGrowthCandidate(c) ? 1 : 0;
  }
};

// The cap applied (before: the candidates before each surfel), and the three flags of the plan: kept in place
// (kept and cloned originals), cloned, split (3 planes of n).
struct ApplyGrowthCap {
  const long long* before;
  long long n, cap;
  signed char* choice;
  int* flags;
  SATSPLAT_HD void operator()(long long i) const {
    const DensifyChoice d = DensifyWithCap(static_cast<DensifyChoice>(choice[i]), before[i], n, cap);
    choice[i] = static_cast<signed char>(d);
    flags[i] = d == DensifyChoice::kKeep || d == DensifyChoice::kClone;
    flags[n + i] = d == DensifyChoice::kClone;
    flags[2 * n + i] = d == DensifyChoice::kSplit;
  }
};

// The rows of the next surfel array: the kept ones in order, then the clones, the split surfels' first children
// and their second children (GradientDensify's order); source_of[row] is the surfel each row comes from.
struct WriteSources {
  const int* flags;
  const long long* positions;  // exclusive sums of the three flags
  long long n, kept, cloned, split;
  int* source_of;
  SATSPLAT_HD void operator()(long long i) const {
    const int s = static_cast<int>(i);
    if (flags[i]) source_of[positions[i]] = s;
    if (flags[n + i]) source_of[kept + positions[n + i]] = s;
    if (flags[2 * n + i]) {
      source_of[kept + cloned + positions[2 * n + i]] = s;
      source_of[kept + cloned + split + positions[2 * n + i]] = s;
    }
  }
};

struct DensifyPlanCounts {
  long long kept = 0, cloned = 0, split = 0;
  long long rows() const { return kept + cloned + 2 * split; }
};

// The plan of one densification of n surfels with the interval's statistics (grad_sum, seen) and the growth cap.
// Buffers of the caller (the executor's memory): choice n, flags 3 n, positions 3 n, source_of 2 n (the most
// rows a densification can make). After it, choice holds each surfel's DensifyChoice after the cap and
// source_of[0 .. rows) the next array's sources.
template <class E>
DensifyPlanCounts DensifyPlanOn(E& e, long long n, const float* opacity_logits, const float* log_scales,
                                const double* grad_sum, const int* seen, const DensifyRule& rule, long long cap,
                                signed char* choice, int* flags, long long* positions, int* source_of) {
  DensifyPlanCounts counts;
  if (n <= 0) return counts;
  e.Launch(n, DensifyCandidates{opacity_logits, log_scales, grad_sum, seen, rule, choice, flags});
  e.ExclusiveScan(flags, positions, n);
  e.Launch(n, ApplyGrowthCap{positions, n, cap, choice, flags});
  long long* totals[3] = {&counts.kept, &counts.cloned, &counts.split};
  for (int k = 0; k < 3; ++k) {
    e.ExclusiveScan(flags + k * n, positions + k * n, n);
    *totals[k] = e.Read(positions + k * n + n - 1) + e.Read(flags + k * n + n - 1);
  }
  e.Launch(n, WriteSources{flags, positions, n, counts.kept, counts.cloned, counts.split, source_of});
  return counts;
}

// The surfel parameters as device planes (splat::Surfels' row-major arrays).
struct SurfelArrays {
  float* means;           // n x 3
  float* quats;           // n x 4
  float* log_scales;      // n x 2
  float* opacity_logits;  // n
  float* features;        // n x channels
  int channels;
};

// Row `row` of the next surfel array from its source (GradientDensify's rules): kept rows as they were, the clone
// originals and the clones with the pair's opacity, each split child offset by its two draws (draws: 4 per split
// surfel in the CPU's order, first child v u, second child v u) with its scales divided by `divisor` and the
// pair's opacity.
struct ApplyDensifyPlan {
  SurfelArrays in, out;
  const signed char* choice;
  const int* source_of;
  const double* draws;
  long long kept, cloned, split;
  float log_divisor;
  SATSPLAT_HD void operator()(long long row) const {
    const long long src = source_of[row];
    for (int j = 0; j < 3; ++j) out.means[3 * row + j] = in.means[3 * src + j];
    for (int j = 0; j < 4; ++j) out.quats[4 * row + j] = in.quats[4 * src + j];
    for (int j = 0; j < 2; ++j) out.log_scales[2 * row + j] = in.log_scales[2 * src + j];
    for (int j = 0; j < in.channels; ++j) out.features[in.channels * row + j] = in.features[in.channels * src + j];
    const float logit = in.opacity_logits[src];
    const bool paired = row >= kept || static_cast<DensifyChoice>(choice[src]) == DensifyChoice::kClone;
    out.opacity_logits[row] = paired ? PairLogit(logit) : logit;
    if (row < kept + cloned) return;
    const long long k = (row - kept - cloned) % split;  // the split surfel's index among the splits
    const int child = row - kept - cloned < split ? 0 : 1;
    float offset[3];
    SplitOffset(in.quats + 4 * src, in.log_scales + 2 * src, draws[4 * k + 2 * child + 1],
                draws[4 * k + 2 * child], offset);
    for (int j = 0; j < 3; ++j) out.means[3 * row + j] += offset[j];
    for (int j = 0; j < 2; ++j) out.log_scales[2 * row + j] -= log_divisor;
  }
};

// One optimiser group's moments (`width` values a surfel) for the next array: the kept rows' moments, zeros for
// the new rows (GradientDensify: AdamGroup::Select, then AppendZeros). One element per thread.
struct ApplyDensifyMoments {
  const double* in;
  double* out;
  const int* source_of;
  long long kept;
  int width;
  SATSPLAT_HD void operator()(long long i) const {
    const long long row = i / width;
    out[i] = row < kept ? in[source_of[row] * static_cast<long long>(width) + i % width] : 0.0;
  }
};

}  // namespace satsplat::optim::kernels
