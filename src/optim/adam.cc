#include "optim/adam.h"

#include <cstddef>

#include "optim/adam_math.h"

namespace satsplat::optim {

namespace {

// Below this many values the step runs on one thread (OpenMP's fork/join costs more than the work).
constexpr std::size_t kMinParallelValues = 1 << 15;

template <typename P, typename G>
void AdamKernelImpl(P* param, const G* grad, double* m, double* v, std::size_t n, int width, const char* active,
                    double learning_rate, double c1, double c2, const AdamOptions& o) {
  // m_hat / (sqrt(v_hat) + eps) with the bias corrections as factors: one division an element, not three.
  const AdamStepConstants k = AdamConstantsOf(learning_rate, c1, c2, o);
  const auto step = [=](std::size_t i) { AdamElement(param + i, double(grad[i]), m + i, v + i, k); };
  const bool parallel = n >= kMinParallelValues;
  if (active == nullptr) {
    const std::ptrdiff_t count = static_cast<std::ptrdiff_t>(n);
#pragma omp parallel for schedule(static) if (parallel)
    for (std::ptrdiff_t i = 0; i < count; ++i) step(std::size_t(i));
    return;
  }
  // Row by row: the inactive rows are skipped whole (no division by the width per element).
  const std::ptrdiff_t rows = static_cast<std::ptrdiff_t>(n / std::size_t(width));
#pragma omp parallel for schedule(static) if (parallel)
  for (std::ptrdiff_t r = 0; r < rows; ++r) {
    if (!active[r]) continue;
    for (std::size_t i = std::size_t(r) * width; i < std::size_t(r + 1) * width; ++i) step(i);
  }
}

}  // namespace

AdamStepConstants AdamConstantsOf(double learning_rate, double c1, double c2, const AdamOptions& o) {
  AdamStepConstants k;
  k.learning_rate = learning_rate;
  k.inv_c1 = 1.0 / c1;
  k.inv_c2 = 1.0 / c2;
  k.beta1 = o.beta1;
  k.beta2 = o.beta2;
  k.epsilon = o.epsilon;
  return k;
}

void AdamKernel(float* param, const float* grad, double* m, double* v, std::size_t n, int width,
                const char* active, double learning_rate, double c1, double c2, const AdamOptions& o) {
  AdamKernelImpl(param, grad, m, v, n, width, active, learning_rate, c1, c2, o);
}

void AdamKernel(double* param, const double* grad, double* m, double* v, std::size_t n, int width,
                const char* active, double learning_rate, double c1, double c2, const AdamOptions& o) {
  AdamKernelImpl(param, grad, m, v, n, width, active, learning_rate, c1, c2, o);
}

void AdamKernel(float* param, const double* grad, double* m, double* v, std::size_t n, int width,
                const char* active, double learning_rate, double c1, double c2, const AdamOptions& o) {
  AdamKernelImpl(param, grad, m, v, n, width, active, learning_rate, c1, c2, o);
}

void AdamGroup::Select(const std::vector<int>& rows, int width) {
  if (m.empty()) return;
  std::vector<double> nm, nv;
  nm.reserve(rows.size() * std::size_t(width));
  nv.reserve(rows.size() * std::size_t(width));
  for (int r : rows) {
    for (int k = 0; k < width; ++k) {
      nm.push_back(m[std::size_t(r) * width + k]);
      nv.push_back(v[std::size_t(r) * width + k]);
    }
  }
  m = std::move(nm);
  v = std::move(nv);
}

void AdamGroup::AppendZeros(int count, int width) {
  if (m.empty()) return;
  m.resize(m.size() + std::size_t(count) * width, 0.0);
  v.resize(v.size() + std::size_t(count) * width, 0.0);
}

}  // namespace satsplat::optim
