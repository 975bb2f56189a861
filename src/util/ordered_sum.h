#pragma once
// A sum over blocks on the OpenMP threads that is the same on any thread count: each block's partial sum is
// taken on one thread, then the partials are added in block order. For translation units built with OpenMP
// (elsewhere the pragma is unknown, a warning).

#include <cstddef>
#include <vector>

namespace satsplat {

// sum_{b < blocks} part(b), part(b) computed in parallel when `parallel`, added in order b = 0, 1, ...
// `part` must be safe to call concurrently for different blocks.
template <typename Part>
double OrderedSum(std::ptrdiff_t blocks, bool parallel, const Part& part) {
  std::vector<double> partial(static_cast<std::size_t>(blocks > 0 ? blocks : 0), 0.0);
#pragma omp parallel for schedule(static) if (parallel)
  for (std::ptrdiff_t b = 0; b < blocks; ++b) partial[static_cast<std::size_t>(b)] = part(b);
  double sum = 0.0;
  for (const double v : partial) sum += v;
  return sum;
}

}  // namespace satsplat
