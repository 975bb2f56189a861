#include "optim/adam.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace satsplat::optim {
namespace {

// Options of the hand computations: Kingma & Ba's betas and an epsilon that still shows in the first step.
AdamOptions HandOptions() {
  AdamOptions o;
  o.beta1 = 0.9;
  o.beta2 = 0.999;
  o.epsilon = 1e-8;
  return o;
}

TEST(Adam, TwoStepsMatchTheUpdateWithBiasCorrectionByHand) {
  const AdamOptions o = HandOptions();
  AdamGroup group;
  group.learning_rate = 0.1;
  double p = 1.0;
  // Step 1, g = 0.5: m = 0.1 g = 0.05, v = 0.001 g^2 = 2.5e-4; m_hat = m / (1 - 0.9) = 0.5,
  // v_hat = v / (1 - 0.999) = 0.25; p = 1 - 0.1 * 0.5 / (0.5 + 1e-8) = 0.900000002 (to 1e-16).
  const double g1 = 0.5;
  group.Update(&p, &g1, 1, o);
  EXPECT_EQ(group.step, 1);
  EXPECT_NEAR(group.m[0], 0.05, 1e-15);
  EXPECT_NEAR(group.v[0], 2.5e-4, 1e-18);
  EXPECT_NEAR(p, 0.900000002, 1e-15);
  // Step 2, g = -1: m = 0.9 (0.05) + 0.1 (-1) = -0.055, v = 0.999 (2.5e-4) + 0.001 (1) = 1.24975e-3;
  // m_hat = -0.055 / (1 - 0.81) = -0.289473684210526, v_hat = 1.24975e-3 / (1 - 0.998001) = 0.625187593796898;
  // p = 0.900000002 + 0.1 * 0.289473684210526 / (sqrt(0.625187593796898) + 1e-8) = 0.936610354240565.
  const double g2 = -1.0;
  group.Update(&p, &g2, 1, o);
  EXPECT_EQ(group.step, 2);
  EXPECT_NEAR(group.m[0], -0.055, 1e-15);
  EXPECT_NEAR(group.v[0], 1.24975e-3, 1e-17);
  EXPECT_NEAR(p, 0.936610354240565, 1e-14);
}

TEST(Adam, TheFirstStepMovesEveryElementByTheLearningRateWhateverTheGradientsScale) {
  // With bias correction m_hat / sqrt(v_hat) = g / |g| on the first step: each element moves by lr against the
  // sign of its gradient (epsilon aside); elements are independent.
  AdamOptions o = HandOptions();
  o.epsilon = 1e-15;
  AdamGroup group;
  group.learning_rate = 0.01;
  std::vector<float> p = {1.0f, 2.0f, -3.0f};
  const std::vector<double> g = {1e-6, -20.0, 3.0};
  group.Update(p.data(), g.data(), p.size(), o);
  EXPECT_NEAR(p[0], 1.0 - 0.01, 1e-6);
  EXPECT_NEAR(p[1], 2.0 + 0.01, 1e-6);
  EXPECT_NEAR(p[2], -3.0 - 0.01, 1e-6);
  ASSERT_EQ(group.m.size(), 3u);
  ASSERT_EQ(group.v.size(), 3u);
  // A zero gradient leaves its element where it is, then and later.
  AdamGroup idle;
  idle.learning_rate = 0.5;
  double q = 4.0;
  const double zero = 0.0;
  idle.Update(&q, &zero, 1, o);
  idle.Update(&q, &zero, 1, o);
  EXPECT_EQ(q, 4.0);
}

TEST(Adam, SelectAndAppendKeepTheMomentsWithTheirRows) {
  const AdamOptions o = HandOptions();
  AdamGroup group;
  group.learning_rate = 0.1;
  std::vector<double> p = {0, 0, 0, 0, 0, 0};        // three rows of width 2
  const std::vector<double> g = {1, 2, 3, 4, 5, 6};  // m = 0.1 g, v = 0.001 g^2 after one step
  group.Update(p.data(), g.data(), p.size(), o);
  group.Select({2, 0}, 2);
  ASSERT_EQ(group.m.size(), 4u);
  EXPECT_NEAR(group.m[0], 0.5, 1e-15);
  EXPECT_NEAR(group.m[1], 0.6, 1e-15);
  EXPECT_NEAR(group.m[2], 0.1, 1e-15);
  EXPECT_NEAR(group.v[3], 0.004, 1e-15);
  group.AppendZeros(1, 2);
  ASSERT_EQ(group.m.size(), 6u);
  EXPECT_EQ(group.m[4], 0.0);
  EXPECT_EQ(group.v[5], 0.0);
  EXPECT_EQ(group.step, 1);  // the step count is the group's, not the rows'
}

// UpdateRows on many rows (the threaded path): the active rows take exactly the step Update gives them, the
// others keep their values and moments; the step count advances once.
TEST(Adam, UpdateRowsStepsTheActiveRowsAsUpdateAndLeavesTheOthers) {
  const AdamOptions o = HandOptions();
  const std::size_t rows = 20000;
  const int width = 3;
  const std::size_t n = rows * width;
  std::vector<float> p0(n), g(n);
  for (std::size_t i = 0; i < n; ++i) {
    p0[i] = float(std::sin(0.37 * double(i)));
    g[i] = float(std::cos(0.11 * double(i)) * (1.0 + double(i % 7)));
  }
  std::vector<char> active(rows);
  for (std::size_t r = 0; r < rows; ++r) active[r] = (r % 3 != 1) ? 1 : 0;
  AdamGroup all, some;
  all.learning_rate = some.learning_rate = 0.05;
  std::vector<float> p_all = p0, p_some = p0;
  for (int step = 0; step < 3; ++step) {
    all.Update(p_all.data(), g.data(), n, o);
    some.UpdateRows(p_some.data(), g.data(), rows, width, active, o);
  }
  EXPECT_EQ(some.step, 3);
  for (std::size_t r = 0; r < rows; ++r) {
    for (int k = 0; k < width; ++k) {
      const std::size_t i = r * width + k;
      if (active[r]) {
        ASSERT_EQ(p_some[i], p_all[i]) << i;
        ASSERT_EQ(some.m[i], all.m[i]) << i;
        ASSERT_EQ(some.v[i], all.v[i]) << i;
      } else {
        ASSERT_EQ(p_some[i], p0[i]) << i;
        ASSERT_EQ(some.m[i], 0.0) << i;
        ASSERT_EQ(some.v[i], 0.0) << i;
      }
    }
  }
}

}  // namespace
}  // namespace satsplat::optim
