#include "util/quantile.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

namespace satsplat {
namespace {

// The plain reference: sort, take the nearest rank.
double SortedQuantile(std::vector<float> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::size_t(std::lround(std::clamp(q, 0.0, 1.0) * double(v.size() - 1)))];
}

TEST(Quantile, MatchesTheSortedNearestRank) {
  std::mt19937 gen(7);
  std::normal_distribution<float> d(3.0f, 10.0f);
  for (const int n : {1, 2, 3, 10, 101, 1000}) {
    std::vector<float> v(static_cast<std::size_t>(n));
    for (float& x : v) x = d(gen);
    for (const double q : {0.0, 0.01, 0.05, 0.25, 0.5, 0.7, 0.95, 0.99, 1.0}) {
      std::vector<float> work = v;
      EXPECT_EQ(QuantileInPlace(work, q), SortedQuantile(v, q)) << "n " << n << " q " << q;
    }
  }
}

TEST(Quantile, RepeatedCallsOnOneVectorAgreeWithTheReference) {
  std::vector<float> v;
  for (int i = 0; i < 500; ++i) v.push_back(float((i * 7919) % 500));  // a permutation of 0..499
  const std::vector<float> original = v;
  EXPECT_EQ(QuantileInPlace(v, 0.99), SortedQuantile(original, 0.99));
  EXPECT_EQ(QuantileInPlace(v, 0.01), SortedQuantile(original, 0.01));
  EXPECT_EQ(QuantileInPlace(v, 0.5), SortedQuantile(original, 0.5));
  EXPECT_EQ(QuantileInPlace(v, 0.5), 250.0);  // round(0.5 * 499) = 250 -> the value 250
}

TEST(Quantile, ClampsTheLevelToTheRange) {
  std::vector<float> v = {5, 1, 4, 2, 3};
  EXPECT_EQ(QuantileInPlace(v, -0.5), 1.0);
  EXPECT_EQ(QuantileInPlace(v, 1.5), 5.0);
}

}  // namespace
}  // namespace satsplat
