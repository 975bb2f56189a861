#include "splat/surfels.h"

#include <gtest/gtest.h>

#include <limits>
#include <stdexcept>

namespace satsplat::splat {
namespace {

// A valid scene of `count` surfels and `channels` feature channels: every value distinct and finite.
Surfels<double> Numbered(int count, int channels) {
  Surfels<double> s(count, channels);
  s.SetZero();
  for (int i = 0; i < count; ++i) {
    s.means_in_tile.row(i) << 1.0 * i, 2.0 * i, 3.0 * i;
    s.quats.row(i) << 1.0, 0.1 * i, 0.2 * i, 0.3 * i;
    s.log_scales.row(i) << -1.0 - i, -2.0 - i;
    s.opacity_logits(i) = 0.5 * i;
    for (int c = 0; c < channels; ++c) s.features(i, c) = 0.01 * (i * channels + c) + 1.0 / 3.0;
  }
  return s;
}

TEST(Surfels, ResizeGivesEveryArrayTheCountAndTheFeaturesTheChannels) {
  Surfels<float> s;
  EXPECT_EQ(s.size(), 0);
  EXPECT_EQ(s.channels(), 0);
  s.Resize(7, 5);
  EXPECT_EQ(s.size(), 7);
  EXPECT_EQ(s.channels(), 5);
  EXPECT_EQ(s.means_in_tile.rows(), 7);
  EXPECT_EQ(s.quats.rows(), 7);
  EXPECT_EQ(s.log_scales.rows(), 7);
  EXPECT_EQ(s.opacity_logits.rows(), 7);
  EXPECT_EQ(s.features.rows(), 7);
  EXPECT_EQ(s.features.cols(), 5);
  s.SetZero();
  EXPECT_NO_THROW(s.Check());
  EXPECT_EQ(s.means_in_tile.squaredNorm() + s.quats.squaredNorm() + s.log_scales.squaredNorm() +
                s.opacity_logits.squaredNorm() + s.features.squaredNorm(),
            0.0f);
  // The constructor is Resize.
  const Surfels<double> d(3, 2);
  EXPECT_EQ(d.size(), 3);
  EXPECT_EQ(d.channels(), 2);
  s.Resize(0, 3);
  EXPECT_EQ(s.size(), 0);
  EXPECT_NO_THROW(s.Check());
}

TEST(Surfels, CheckThrowsWhenTheArraysDisagreeInLength) {
  const Surfels<double> good = Numbered(4, 3);
  EXPECT_NO_THROW(good.Check());
  Surfels<double> s = good;
  s.quats.conservativeResize(3, 4);
  EXPECT_THROW(s.Check(), std::invalid_argument);
  s = good;
  s.log_scales.conservativeResize(5, 2);
  EXPECT_THROW(s.Check(), std::invalid_argument);
  s = good;
  s.opacity_logits.conservativeResize(2);
  EXPECT_THROW(s.Check(), std::invalid_argument);
  s = good;
  s.features.conservativeResize(0, 3);
  EXPECT_THROW(s.Check(), std::invalid_argument);
  s = good;
  s.means_in_tile.conservativeResize(1, 3);
  EXPECT_THROW(s.Check(), std::invalid_argument);
}

TEST(Surfels, CheckThrowsOnANonFiniteValueInAnyArray) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const Surfels<double> good = Numbered(4, 3);
  for (const double bad : {nan, inf, -inf}) {
    Surfels<double> s = good;
    s.means_in_tile(2, 1) = bad;
    EXPECT_THROW(s.Check(), std::invalid_argument);
    s = good;
    s.quats(0, 3) = bad;
    EXPECT_THROW(s.Check(), std::invalid_argument);
    s = good;
    s.log_scales(3, 0) = bad;
    EXPECT_THROW(s.Check(), std::invalid_argument);
    s = good;
    s.opacity_logits(1) = bad;
    EXPECT_THROW(s.Check(), std::invalid_argument);
    s = good;
    s.features(2, 2) = bad;
    EXPECT_THROW(s.Check(), std::invalid_argument);
  }
}

TEST(Surfels, CheckFindsANonFiniteFloatAnywhereInALargeModel) {
  // Large enough for the threaded check; the bad value at the first, a middle and the last element.
  const int n = 100000;
  Surfels<float> good(n, 3);
  good.SetZero();
  good.quats.col(0).setOnes();
  EXPECT_NO_THROW(good.Check());
  for (const float bad : {std::numeric_limits<float>::quiet_NaN(), std::numeric_limits<float>::infinity(),
                          -std::numeric_limits<float>::infinity()}) {
    for (const int i : {0, n / 2 + 7, n - 1}) {
      Surfels<float> s = good;
      s.features(i, 2) = bad;
      EXPECT_THROW(s.Check(), std::invalid_argument) << i;
      s = good;
      s.means_in_tile(i, 0) = bad;
      EXPECT_THROW(s.Check(), std::invalid_argument) << i;
    }
  }
  // The largest finite values and subnormals are finite.
  Surfels<float> edge = good;
  edge.features(3, 0) = std::numeric_limits<float>::max();
  edge.features(4, 1) = -std::numeric_limits<float>::max();
  edge.opacity_logits(5) = std::numeric_limits<float>::denorm_min();
  EXPECT_NO_THROW(edge.Check());
}

TEST(Surfels, CastConvertsEveryArrayElementByElement) {
  const Surfels<double> d = Numbered(5, 4);
  const Surfels<float> f = d.Cast<float>();
  ASSERT_EQ(f.size(), 5);
  ASSERT_EQ(f.channels(), 4);
  for (int i = 0; i < 5; ++i) {
    for (int k = 0; k < 3; ++k) EXPECT_EQ(f.means_in_tile(i, k), static_cast<float>(d.means_in_tile(i, k)));
    for (int k = 0; k < 4; ++k) EXPECT_EQ(f.quats(i, k), static_cast<float>(d.quats(i, k)));
    for (int k = 0; k < 2; ++k) EXPECT_EQ(f.log_scales(i, k), static_cast<float>(d.log_scales(i, k)));
    EXPECT_EQ(f.opacity_logits(i), static_cast<float>(d.opacity_logits(i)));
    for (int c = 0; c < 4; ++c) EXPECT_EQ(f.features(i, c), static_cast<float>(d.features(i, c)));
  }
  // Float to double and back is exact.
  const Surfels<float> back = f.Cast<double>().Cast<float>();
  EXPECT_EQ(back.means_in_tile, f.means_in_tile);
  EXPECT_EQ(back.quats, f.quats);
  EXPECT_EQ(back.log_scales, f.log_scales);
  EXPECT_EQ(back.opacity_logits, f.opacity_logits);
  EXPECT_EQ(back.features, f.features);
}

}  // namespace
}  // namespace satsplat::splat
