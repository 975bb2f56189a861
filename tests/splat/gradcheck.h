#pragma once
// Central finite differences over every surfel parameter and a camera translation, in double precision.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <string>

#include "splat/surfels.h"

namespace satsplat::splat::testing {

// Step of the central differences (double precision; truncation error ~ h^2, rounding ~ 1e-16 / h).
inline constexpr double kFiniteDiffStep = 1e-6;

// Compares one block of analytic gradients with central differences of `loss` obtained by perturbing the
// entries of `param` in place. Passes when max |analytic - numeric| <= rtol * max(max |numeric|, floor).
template <typename Matrix>
void ExpectBlockMatches(const std::string& name, Matrix* param, const Matrix& analytic,
                        const std::function<double()>& loss, double rtol = 1e-5, double floor = 1e-2,
                        bool expect_nonzero = true) {
  double max_err = 0.0, max_num = 0.0;
  Eigen::Index worst = -1;
  double worst_a = 0, worst_n = 0;
  for (Eigen::Index k = 0; k < param->size(); ++k) {
    double& x = param->data()[k];
    const double x0 = x;
    x = x0 + kFiniteDiffStep;
    const double lp = loss();
    x = x0 - kFiniteDiffStep;
    const double lm = loss();
    x = x0;
    const double num = (lp - lm) / (2 * kFiniteDiffStep);
    const double err = std::abs(num - analytic.data()[k]);
    max_num = std::max(max_num, std::abs(num));
    if (err > max_err) {
      max_err = err;
      worst = k;
      worst_a = analytic.data()[k];
      worst_n = num;
    }
  }
  const double scale = std::max(max_num, floor);
  EXPECT_LE(max_err, rtol * scale) << name << ": worst entry " << worst << " analytic " << worst_a << " numeric "
                                   << worst_n << " (block max |numeric| " << max_num << ")";
  // A block whose gradient is identically zero would pass trivially: the scenes are built so that it is not.
  if (expect_nonzero) {
    EXPECT_GT(max_num, 1e-6) << name << ": numeric gradient is zero everywhere";
  }
}

// Every parameter block of `surfels` against `grads`.
inline void ExpectSurfelGradsMatch(const std::string& what, Surfels<double>* surfels, const Surfels<double>& grads,
                                   const std::function<double()>& loss, bool check_features = true,
                                   bool weights_matter = true) {
  ExpectBlockMatches(what + " means", &surfels->means_in_tile, grads.means_in_tile, loss);
  ExpectBlockMatches(what + " quats", &surfels->quats, grads.quats, loss);
  // The value of a surfel at a pixel (its plane's depth there) does not depend on its scales or opacity: an
  // output that depends on values only (the median) has zero gradient there, which is checked as well.
  ExpectBlockMatches(what + " log_scales", &surfels->log_scales, grads.log_scales, loss, 1e-5, 1e-2,
                     weights_matter);
  ExpectBlockMatches(what + " opacity_logits", &surfels->opacity_logits, grads.opacity_logits, loss, 1e-5, 1e-2,
                     weights_matter);
  ExpectBlockMatches(what + " features", &surfels->features, grads.features, loss, 1e-5, 1e-2, check_features);
}

}  // namespace satsplat::splat::testing
