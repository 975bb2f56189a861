#pragma once
// Order statistics shared by the optimiser, the simulator and the quicklooks.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <iterator>
#include <vector>

namespace satsplat {

// The q-quantile of v by the nearest rank, round(q * (n - 1)) of the sorted values (q is clamped to [0, 1]).
// Reorders v (std::nth_element: linear time on average); v must not be empty. Repeated calls on the same vector
// are correct in any order, since nth_element only needs the values, not their order.
template <typename T>
double QuantileInPlace(std::vector<T>& v, double q) {
  const double rank = std::clamp(q, 0.0, 1.0) * double(v.size() - 1);
  const auto it = v.begin() + std::ptrdiff_t(std::lround(rank));
  std::nth_element(v.begin(), it, v.end());
  return double(*it);
}

}  // namespace satsplat
