// Ranges of the optimisation's options (util/options.h): the one place they are checked; the job configuration
// (jobs/config.cc) binds its keys to these fields.

#include "util/options.h"

#include <cmath>

#include "optim/novel_view_ranges.h"
#include "optim/trainer.h"

namespace satsplat::optim {
namespace {
// Upper bounds that only catch a typo (a learning rate of 100 per step is never meant).
constexpr double kMaxLearningRate = 10.0;
constexpr int kMaxIterations = 1 << 30;
constexpr int kMaxRefineImagePx = 4096;
constexpr int kMinRefineImagePx = 16;
}  // namespace

void LearningRates::Check() const {
  SATSPLAT_CHECK_OPTION_RANGE(color_correction, 0.0, kMaxLearningRate);
  SATSPLAT_CHECK_OPTION_RANGE(colors, 0.0, kMaxLearningRate);
  SATSPLAT_CHECK_OPTION_RANGE(ambient, 0.0, kMaxLearningRate);
  SATSPLAT_CHECK_OPTION_RANGE(means, 0.0, kMaxLearningRate);
  SATSPLAT_CHECK_OPTION_RANGE(means_final_ratio, 0.0, 1.0);
  SATSPLAT_CHECK_OPTION_RANGE(opacities, 0.0, kMaxLearningRate);
  SATSPLAT_CHECK_OPTION_RANGE(rotations, 0.0, kMaxLearningRate);
  SATSPLAT_CHECK_OPTION_RANGE(scales, 0.0, kMaxLearningRate);
  SATSPLAT_CHECK_OPTION_RANGE(camera_offsets, 0.0, kMaxLearningRate);
}

void DensifyOptions::Check() const {
  SATSPLAT_CHECK_OPTION_RANGE(every, 1, kMaxIterations);
  SATSPLAT_CHECK_OPTION_RANGE(start, 0, kMaxIterations);
  SATSPLAT_CHECK_OPTION_RANGE(stop, 0, kMaxIterations);
  SATSPLAT_CHECK_OPTIONS_AGREE(stop >= start, stop, fmt::format("must be >= densification.start ({})", start));
  SATSPLAT_CHECK_OPTION_FINITE_GE(grad_threshold, 0.0);
  SATSPLAT_CHECK_OPTION_RANGE(reference_image_px, 1.0, 1e6);
  SATSPLAT_CHECK_OPTION_FINITE_GE(split_scale_m, 0.0);
  SATSPLAT_CHECK_OPTION_GT(split_scale_divisor, 1.0);
  SATSPLAT_CHECK_OPTION_RANGE(prune_opacity, 0.0, 0.999);
  SATSPLAT_CHECK_OPTION_RANGE(max_growth, 1.0, 1000.0);
}

void MultiscaleOptions::Check() const {
  SATSPLAT_CHECK_OPTION_RANGE(image_size, kMinRefineImagePx, kMaxRefineImagePx);
  CheckNovelViewRanges(target_grid, zoom_min, zoom_max, elevation_min_deg, elevation_max_deg);
}

void CheckNovelViewRanges(double target_grid, double zoom_min, double zoom_max, double elevation_min_deg,
                          double elevation_max_deg) {
  SATSPLAT_CHECK_OPTION_RANGE(zoom_min, 0.01, 100.0);
  SATSPLAT_CHECK_OPTION_RANGE(zoom_max, 0.01, 100.0);
  SATSPLAT_CHECK_OPTIONS_AGREE(zoom_max >= zoom_min, zoom_max, fmt::format("must be >= zoom_min ({})", zoom_min));
  // Below 90 deg: the novel camera's f x up vanishes at nadir (geo/affine.h, NovelCamera).
  SATSPLAT_CHECK_OPTION_RANGE(elevation_min_deg, 0.1, 89.9);
  SATSPLAT_CHECK_OPTION_RANGE(elevation_max_deg, 0.1, 89.9);
  SATSPLAT_CHECK_OPTIONS_AGREE(elevation_max_deg >= elevation_min_deg, elevation_max_deg,
                               fmt::format("must be >= elevation_min_deg ({})", elevation_min_deg));
  SATSPLAT_CHECK_OPTION_RANGE(target_grid, 0.0, 1.0);
}

void OptimiseOptions::Check() const {
  SATSPLAT_CHECK_OPTION_RANGE(iterations, 0, kMaxIterations);
  SATSPLAT_CHECK_OPTION_RANGE(depth_prior_iterations, 0, kMaxIterations);
  SATSPLAT_CHECK_OPTION_RANGE(appearance_warmup, 0, kMaxIterations);
  SATSPLAT_CHECK_OPTION_RANGE(shadow_density, 1e-6, 100.0);
  SATSPLAT_CHECK_OPTION_RANGE(shadow_bias_m, 0.0, 100.0);
  SATSPLAT_CHECK_OPTION_RANGE(sun_margin_factor, 1.0, 8.0);
  SATSPLAT_CHECK_NESTED(weights);
  SATSPLAT_CHECK_NESTED(lr);
  SATSPLAT_CHECK_NESTED(densification);
  SATSPLAT_CHECK_NESTED(refine);
}

}  // namespace satsplat::optim
