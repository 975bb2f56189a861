#pragma once
// Adam (Kingma & Ba 2015) over named parameter groups, each with its own learning rate (paper, Implementation:
// colour correction 1e-4, colours 2.5e-3, ambient 1e-2, means 2.5e-2, opacities 7.5e-2, rotations and scales
// 1e-3). Moments are kept per element so densification can select, append and prune them with the surfels.

#include <Eigen/Core>
#include <cmath>
#include <cstddef>
#include <map>
#include <string>
#include <vector>

namespace satsplat::optim {

struct AdamOptions {
  double beta1 = 0.9;  // Kingma & Ba defaults, as 3DGS
  double beta2 = 0.999;
  double epsilon = 1e-15;  // 3DGS's epsilon (gradients of mean losses are tiny)
};

// One group: the moments of a flat parameter array and the group's step count (bias correction). Elements that
// densification adds start with zero moments, as in 3DGS.
struct AdamGroup {
  double learning_rate = 0;
  std::vector<double> m, v;
  long step = 0;

  // p -= lr * m_hat / (sqrt(v_hat) + eps) for the `n` values at `param` with gradient `grad`.
  template <typename P, typename G>
  void Update(P* param, const G* grad, std::size_t n, const AdamOptions& o);
  // The same over `rows` rows of `width` values, for the rows where active[r] only: their moments and values take
  // the step, the others keep both (no momentum for a row the step's loss does not reach, as in the sparse Adam
  // of 3DGS's successors). The step count, and with it the bias correction, advances once per call.
  template <typename P, typename G>
  void UpdateRows(P* param, const G* grad, std::size_t rows, int width, const std::vector<char>& active,
                  const AdamOptions& o);
  // Keeps the moments of `rows` (each `width` values wide), in that order.
  void Select(const std::vector<int>& rows, int width);
  // Appends zero moments for `count` rows of `width`.
  void AppendZeros(int count, int width);
};

// The element-wise step of Update and UpdateRows over values [begin, end) of rows of `width` (active == nullptr:
// every row), with the bias corrections c1 = 1 - beta1^t, c2 = 1 - beta2^t. Runs on the OpenMP threads for
// large groups; each element's arithmetic is the same on any thread count (adam.cc).
struct AdamStepConstants;  // adam_math.h
// The per-element constants of one step (adam_math.h) from the learning rate and the bias corrections.
AdamStepConstants AdamConstantsOf(double learning_rate, double c1, double c2, const AdamOptions& o);

void AdamKernel(float* param, const float* grad, double* m, double* v, std::size_t n, int width,
                const char* active, double learning_rate, double c1, double c2, const AdamOptions& o);
void AdamKernel(double* param, const double* grad, double* m, double* v, std::size_t n, int width,
                const char* active, double learning_rate, double c1, double c2, const AdamOptions& o);
void AdamKernel(float* param, const double* grad, double* m, double* v, std::size_t n, int width,
                const char* active, double learning_rate, double c1, double c2, const AdamOptions& o);

template <typename P, typename G>
void AdamGroup::Update(P* param, const G* grad, std::size_t n, const AdamOptions& o) {
  if (m.size() != n) {
    m.assign(n, 0.0);
    v.assign(n, 0.0);
  }
  ++step;
  const double c1 = 1.0 - std::pow(o.beta1, double(step)), c2 = 1.0 - std::pow(o.beta2, double(step));
  AdamKernel(param, grad, m.data(), v.data(), n, 1, nullptr, learning_rate, c1, c2, o);
}

template <typename P, typename G>
void AdamGroup::UpdateRows(P* param, const G* grad, std::size_t rows, int width, const std::vector<char>& active,
                           const AdamOptions& o) {
  const std::size_t n = rows * std::size_t(width);
  if (m.size() != n) {
    m.assign(n, 0.0);
    v.assign(n, 0.0);
  }
  ++step;
  const double c1 = 1.0 - std::pow(o.beta1, double(step)), c2 = 1.0 - std::pow(o.beta2, double(step));
  AdamKernel(param, grad, m.data(), v.data(), n, width, active.data(), learning_rate, c1, c2, o);
}

}  // namespace satsplat::optim
