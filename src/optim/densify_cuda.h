#pragma once
// Densification's per-surfel work (densify.h) on a CUDA device: the interval's statistics after a view's backward
// and the selection's plan (densify_kernels.h: DensifyCandidate, the growth cap by an exclusive scan, the rows of
// the next surfel array). Host arrays in and out: the kernels are those a device-resident step launches on its
// buffers; these entry points are their parity checks against GradientDensify's. No CUDA type here.

#include <vector>

#include "optim/densify.h"
#include "util/rng.h"

namespace satsplat::optim {

// SelectForDensify on device `device`; *source_of (when not null): the surfel each row of the next array comes
// from (keep, then clone, then split twice: GradientDensify's order). std::invalid_argument when the statistics do
// not match the surfels, std::runtime_error on a device failure.
DensifySelection SelectForDensifyCuda(int device, const splat::Surfels<float>& surfels,
                                      const splat::DensifyStats& stats, const DensifyOptions& options,
                                      long long cap, std::vector<int>* source_of = nullptr);

// GradientDensify's densification on the device for the interval's statistics and the growth cap: *surfels
// replaced by the next array (kept, clones, split children), each group's moments likewise (empty groups stay
// empty), the split offsets drawn from *rng in the CPU's order. The parity check of the device's whole
// densification.
void DensifyCuda(int device, const splat::DensifyStats& stats, const DensifyOptions& options, long long cap,
                 Rng* rng, splat::Surfels<float>* surfels, const std::vector<SurfelMoments>& moments);

// GradientDensify::AfterBackward's accumulation on the device: each surfel that `view` saw adds its
// ReferenceNdcGrad to *interval and one to its count. Same sizes, else std::invalid_argument.
void AccumulateViewStatsCuda(int device, const splat::DensifyStats& view, double loss_pixels, double reference_px,
                             splat::DensifyStats* interval);

}  // namespace satsplat::optim
