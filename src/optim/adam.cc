#include "optim/adam.h"

#include <cstddef>

namespace satsplat::optim {

namespace {

// Below this many values the step runs on one thread (OpenMP's fork/join costs more than the work).
constexpr std::size_t kMinParallelValues = 1 << 15;

template <typename P, typename G>
void AdamKernelImpl(P* param, const G* grad, double* m, double* v, std::size_t n, int width, const char* active,
                    double learning_rate, double c1, double c2, const AdamOptions& o) {
  const std::ptrdiff_t count = static_cast<std::ptrdiff_t>(n);
#pragma omp parallel for schedule(static) if (n >= kMinParallelValues)
  for (std::ptrdiff_t i = 0; i < count; ++i) {
    if (active != nullptr && !active[i / width]) continue;
    const double g = double(grad[i]);
    m[i] = o.beta1 * m[i] + (1 - o.beta1) * g;
    v[i] = o.beta2 * v[i] + (1 - o.beta2) * g * g;
    const double mh = m[i] / c1, vh = v[i] / c2;
    param[i] = P(double(param[i]) - learning_rate * mh / (std::sqrt(vh) + o.epsilon));
  }
}

}  // namespace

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
