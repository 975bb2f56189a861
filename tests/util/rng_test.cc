#include "util/rng.h"

#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include "util/error.h"

namespace satsplat {
namespace {

// A few draws of every kind, in a fixed order.
std::vector<double> Draws(Rng& rng, int count) {
  std::vector<double> out;
  for (int i = 0; i < count; ++i) {
    out.push_back(rng.Uniform(-2.0, 5.0));
    out.push_back(rng.Normal(1.0, 3.0));
    out.push_back(double(rng.Integer(-10, 10)));
  }
  return out;
}

TEST(Rng, TheSameSeedGivesTheSameSequenceAndAnotherSeedAnother) {
  Rng a(42), b(42), c(43);
  const std::vector<double> da = Draws(a, 50);
  EXPECT_EQ(da, Draws(b, 50));
  EXPECT_NE(da, Draws(c, 50));
}

TEST(Rng, TheEngineIsTheStandardMersenneTwisterOfTheSeed) {
  Rng rng(7);
  std::mt19937_64 reference(7);
  for (int i = 0; i < 10; ++i) EXPECT_EQ(rng.engine()(), reference());
}

TEST(Rng, DrawsStayInTheirRanges) {
  Rng rng(1);
  bool lo_seen = false, hi_seen = false;
  for (int i = 0; i < 2000; ++i) {
    const double u = rng.Uniform(-2.0, 5.0);
    EXPECT_GE(u, -2.0);
    EXPECT_LT(u, 5.0);
    const std::int64_t k = rng.Integer(3, 6);  // both ends included
    EXPECT_GE(k, 3);
    EXPECT_LE(k, 6);
    lo_seen |= k == 3;
    hi_seen |= k == 6;
  }
  EXPECT_TRUE(lo_seen);
  EXPECT_TRUE(hi_seen);
}

TEST(Rng, ARestoredStateResumesTheSameSequence) {
  Rng rng(2024);
  Draws(rng, 17);  // move away from the seeded state
  const std::string state = rng.State();
  const std::vector<double> next = Draws(rng, 40);
  // Back into the same generator, and into one seeded otherwise.
  rng.SetState(state);
  EXPECT_EQ(Draws(rng, 40), next);
  Rng other(5);
  other.SetState(state);
  EXPECT_EQ(Draws(other, 40), next);
  EXPECT_EQ(other.State(), rng.State());
  // Saving does not move the generator.
  const std::string again = other.State();
  EXPECT_EQ(other.State(), again);
}

TEST(Rng, AnInvalidStateThrowsAndLeavesTheGeneratorAsItWas) {
  Rng rng(9);
  const std::string before = rng.State();
  EXPECT_THROW(rng.SetState("not a generator state"), Error);
  EXPECT_THROW(rng.SetState(""), Error);
  EXPECT_EQ(rng.State(), before);
}

}  // namespace
}  // namespace satsplat
