#pragma once
// The ranges a novel-view sampler's options must lie in (the paper's novel camera: NDC targets, zoom,
// elevation), checked once for the multi-scale refinement (optim::MultiscaleOptions) and the refine stage's
// pseudo views (refine::SamplerOptions). OptionError names the field (util/options.h).

namespace satsplat::optim {

void CheckNovelViewRanges(double target_grid, double zoom_min, double zoom_max, double elevation_min_deg,
                          double elevation_max_deg);

}  // namespace satsplat::optim
