#pragma once
// One element's Adam step (Kingma & Ba 2015, with the bias corrections as factors): the single definition the CPU
// step (adam.cc) and the device's (adam_cuda.cu) run, as pair_math.h is for the rasterizer. Scalar maths only,
// SATSPLAT_HD.

#include "splat/pair_math.h"

namespace satsplat::optim {

// The step's constants: the learning rate, 1 / (1 - beta1^t), 1 / (1 - beta2^t), beta1, beta2 and epsilon.
struct AdamStepConstants {
  double learning_rate = 0;
  double inv_c1 = 1, inv_c2 = 1;
  double beta1 = 0.9, beta2 = 0.999, epsilon = 1e-15;
};

// m = b1 m + (1 - b1) g, v = b2 v + (1 - b2) g^2, p -= lr (m / c1) / (sqrt(v / c2) + eps), in double.
template <typename P>
SATSPLAT_HD_INLINE void AdamElement(P* param, double g, double* m, double* v, const AdamStepConstants& k) {
  *m = k.beta1 * *m + (1 - k.beta1) * g;
  *v = k.beta2 * *v + (1 - k.beta2) * g * g;
  *param = static_cast<P>(static_cast<double>(*param) -
                          k.learning_rate * (*m * k.inv_c1) / (splat::MathSqrt(*v * k.inv_c2) + k.epsilon));
}

}  // namespace satsplat::optim
