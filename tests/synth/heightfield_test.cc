#include "synth/heightfield.h"

#include <gtest/gtest.h>

#include "test_main.h"
#include "util/rng.h"

namespace satsplat::synth {
namespace {

// The naive reference: march along the ray in tiny steps and report where it first goes below a column top.
std::optional<Eigen::Vector3d> MarchDown(const Heightfield& h, const Eigen::Vector3d& o,
                                         const Eigen::Vector3d& d) {
  constexpr double kStep = 1e-3;
  for (double t = 0; t < 500; t += kStep) {
    const Eigen::Vector3d p = o + t * d;
    if (p.z() <= h.HeightAt(p.x(), p.y())) return p;
  }
  return std::nullopt;
}

bool MarchUpOccluded(const Heightfield& h, const Eigen::Vector3d& p, const Eigen::Vector3d& s) {
  constexpr double kStep = 2e-3;
  for (double t = 5e-3; t < 300; t += kStep) {
    const Eigen::Vector3d q = p + t * s;
    if (q.z() > h.max_height()) return false;
    if (q.z() < h.HeightAt(q.x(), q.y()) - Heightfield::kShadowToleranceM) return true;
  }
  return false;
}

Heightfield RandomBlocks(std::uint64_t seed) {
  Heightfield h(60, 50, -5.0, -4.0, 0.2, 0.0f, 0.0f);
  Rng rng(seed);
  for (int b = 0; b < 8; ++b) {
    const int x0 = int(rng.Integer(0, 50)), y0 = int(rng.Integer(0, 40));
    const int w = int(rng.Integer(2, 10)), d = int(rng.Integer(2, 10));
    const float top = float(rng.Uniform(0.5, 4.0));
    for (int y = y0; y < std::min(50, y0 + d); ++y)
      for (int x = x0; x < std::min(60, x0 + w); ++x) h.at(x, y) = std::max(h.at(x, y), top);
  }
  h.Finalize();
  return h;
}

TEST(Heightfield, IntersectionMatchesANaiveMarch) {
  const Heightfield h = RandomBlocks(testing::TestSeed());
  Rng rng(testing::TestSeed() + 1);
  int walls = 0;
  for (int k = 0; k < 300; ++k) {
    const double zen = rng.Uniform(0, 0.7), az = rng.Uniform(0, 2 * M_PI);
    const Eigen::Vector3d d(-std::sin(az) * std::sin(zen), -std::cos(az) * std::sin(zen), -std::cos(zen));
    const Eigen::Vector3d target(rng.Uniform(-4, 6), rng.Uniform(-3, 5), 0);
    const Eigen::Vector3d start = target + (6.0 / d.z()) * d;  // 6 m up the ray, above every column
    const auto hit = h.Intersect(start, d);
    const auto ref = MarchDown(h, start, d);
    ASSERT_TRUE(hit && ref);
    EXPECT_LT((hit->point - *ref).norm(), 5e-3) << "ray " << k;
    walls += hit->wall;
  }
  EXPECT_GT(walls, 0) << "no ray met a wall: the test would not exercise them";
}

TEST(Heightfield, ShadowRaysMatchANaiveMarch) {
  const Heightfield h = RandomBlocks(testing::TestSeed());
  Rng rng(testing::TestSeed() + 2);
  int shadowed = 0, agree = 0, total = 0;
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d p(rng.Uniform(-4.9, 6.9), rng.Uniform(-3.9, 5.9), 0);
    Eigen::Vector3d q = p;
    q.z() = h.HeightAt(p.x(), p.y());
    const double el = rng.Uniform(0.3, 1.4), az = rng.Uniform(0, 2 * M_PI);
    const Eigen::Vector3d s(std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el));
    const bool fast = h.Occluded(q, s);
    const bool ref = MarchUpOccluded(h, q, s);
    agree += fast == ref;
    shadowed += ref;
    ++total;
  }
  EXPECT_EQ(agree, total);
  EXPECT_GT(shadowed, 10);
}

}  // namespace
}  // namespace satsplat::synth
