// The Adam step on the CUDA device against the CPU's (AdamKernelCuda against AdamKernel): the parameters and
// both moments to the bit, over every row and over the active rows only. Skips where no CUDA device can be used.
#include "optim/adam_cuda.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "optim/adam.h"
#include "splat/rasterizer_cuda.h"
#include "test_main.h"

namespace satsplat::optim {
namespace {

TEST(AdamCuda, StepsAsTheCpuDoesToTheBit) {
  if (!splat::CudaDeviceAvailable()) GTEST_SKIP() << "no CUDA device";
  const int rows = 3001, width = 7;
  const std::size_t n = std::size_t(rows) * width;
  std::mt19937_64 rng(satsplat::testing::TestSeed());
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<float> param(n), grad(n);
  std::vector<double> m(n), v(n);
  for (std::size_t i = 0; i < n; ++i) {
    param[i] = float(normal(rng));
    grad[i] = float(1e-3 * normal(rng));
    m[i] = 1e-4 * normal(rng);
    v[i] = 1e-7 * std::abs(normal(rng));
  }
  std::vector<char> active(rows);
  for (int r = 0; r < rows; ++r) active[std::size_t(r)] = char(r % 3 != 0);
  AdamOptions o;
  const double lr = 2.5e-3, c1 = 1 - std::pow(o.beta1, 4.0), c2 = 1 - std::pow(o.beta2, 4.0);
  for (const bool sparse : {false, true}) {
    SCOPED_TRACE(sparse ? "active rows" : "every row");
    std::vector<float> p_cpu = param, p_gpu = param;
    std::vector<double> m_cpu = m, m_gpu = m, v_cpu = v, v_gpu = v;
    const char* act = sparse ? active.data() : nullptr;
    AdamKernel(p_cpu.data(), grad.data(), m_cpu.data(), v_cpu.data(), n, width, act, lr, c1, c2, o);
    AdamKernelCuda(0, p_gpu.data(), grad.data(), m_gpu.data(), v_gpu.data(), n, width, act,
                   AdamConstantsOf(lr, c1, c2, o));
    EXPECT_EQ(p_gpu, p_cpu);
    EXPECT_EQ(m_gpu, m_cpu);
    EXPECT_EQ(v_gpu, v_cpu);
    EXPECT_NE(p_cpu, param);  // the step moved them
  }
}

}  // namespace
}  // namespace satsplat::optim
