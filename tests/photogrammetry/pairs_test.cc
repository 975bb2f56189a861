#include "photogrammetry/pairs.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>

#include "stereo_views.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {
namespace {

using testing::SyntheticImage;
using testing::SyntheticScene;

constexpr double kDeg = M_PI / 180.0;

struct ViewSpec {
  std::string name;
  double zenith_deg, azimuth_deg;
};

std::vector<io::SatImage> Images(const SyntheticScene& s, const std::vector<ViewSpec>& specs) {
  std::vector<io::SatImage> out;
  for (const auto& v : specs)
    out.push_back(SyntheticImage(v.name, s.frame, s.box, v.zenith_deg, v.azimuth_deg, 0));
  return out;
}

// Angle between two views given by zenith and azimuth (spherical law of cosines), independent of the RPCs.
double ExpectedAngle(const ViewSpec& a, const ViewSpec& b) {
  const double c = std::cos(a.zenith_deg * kDeg) * std::cos(b.zenith_deg * kDeg) +
                   std::sin(a.zenith_deg * kDeg) * std::sin(b.zenith_deg * kDeg) *
                       std::cos((a.azimuth_deg - b.azimuth_deg) * kDeg);
  return std::acos(std::clamp(c, -1.0, 1.0)) / kDeg;
}

UtcTime Date(int y, int m, int d, int hour = 16) {
  UtcTime t;
  t.year = y;
  t.month = m;
  t.day = d;
  t.hour = hour;
  return t;
}

std::string Key(const StereoPair& p) { return p.name_a + "-" + p.name_b; }

TEST(Pairs, KeepsThePairsWithinTheAngleRange) {
  const SyntheticScene s;
  const std::vector<ViewSpec> specs = {{"A", 3, 0}, {"B", 15, 90}, {"C", 38, 95}, {"D", 4, 180}, {"E", 20, 250}};
  const auto images = Images(s, specs);
  PairSelectionOptions o;
  o.max_pairs = 100;
  const std::vector<StereoPair> pairs = SelectPairs(images, s.frame, s.box, o);
  std::set<std::string> expected, got;
  for (std::size_t i = 0; i < specs.size(); ++i) {
    for (std::size_t j = i + 1; j < specs.size(); ++j) {
      const double a = ExpectedAngle(specs[i], specs[j]);
      if (a >= 5.1 && a <= 29.9) expected.insert(specs[i].name + "-" + specs[j].name);
      if (a < 4.9 || a > 30.1) continue;  // too close to a bound to assert either way
      bool found = false;
      for (const auto& p : pairs) {
        if (p.name_a == specs[i].name && p.name_b == specs[j].name) {
          found = true;
          EXPECT_NEAR(p.intersection_angle_deg, a, 0.1) << Key(p);
        }
      }
      if (a >= 5.1 && a <= 29.9) {
        EXPECT_TRUE(found) << specs[i].name << "-" << specs[j].name << " " << a;
      }
    }
  }
  for (const auto& p : pairs) {
    got.insert(Key(p));
    EXPECT_GE(p.intersection_angle_deg, 5.0);
    EXPECT_LE(p.intersection_angle_deg, 30.0);
    EXPECT_LT(p.a, p.b);
    EXPECT_EQ(images[p.a].name, p.name_a);
    // No metadata: both terms missing, said so.
    EXPECT_EQ(p.missing_terms, 2);
    EXPECT_FALSE(p.notes.empty());
  }
  EXPECT_EQ(got, expected);
  EXPECT_GE(got.size(), 3u);
  // Some pairs are out of range (A-D at 7 deg is in, A-C at 35 deg is out).
  EXPECT_EQ(got.count("A-C"), 0u);

  // A narrower configured range keeps fewer.
  o.min_intersection_deg = 15;
  o.max_intersection_deg = 25;
  for (const auto& p : SelectPairs(images, s.frame, s.box, o)) {
    EXPECT_GE(p.intersection_angle_deg, 15.0);
    EXPECT_LE(p.intersection_angle_deg, 25.0);
  }
}

TEST(Pairs, WithoutMetadataTheAngleNearestTheMiddleOfTheRangeWins) {
  const SyntheticScene s;
  // A-B about 8 deg, A-C about 17 deg, B-C about 25 deg.
  const std::vector<ViewSpec> specs = {{"A", 0.5, 0}, {"B", 8, 90}, {"C", 17, 270}};
  const auto pairs = SelectPairs(Images(s, specs), s.frame, s.box);
  ASSERT_EQ(pairs.size(), 3u);
  EXPECT_EQ(Key(pairs[0]), "A-C");
  for (std::size_t k = 1; k < pairs.size(); ++k) {
    EXPECT_GE(std::abs(pairs[k].intersection_angle_deg - 17.5),
              std::abs(pairs[k - 1].intersection_angle_deg - 17.5));
  }
}

TEST(Pairs, RankedByDateGapThenSun) {
  const SyntheticScene s;
  // Three views about 17 deg apart from each other.
  const std::vector<ViewSpec> specs = {{"A", 10, 0}, {"B", 10, 120}, {"C", 10, 240}};
  auto images = Images(s, specs);
  for (auto& im : images) {
    im.sun_azimuth_deg = 150;
    im.sun_elevation_deg = 50;
  }
  // Same season a year apart (5 days of year), then half a year apart.
  images[0].acquisition_time = Date(2015, 3, 1);  // day 59
  images[1].acquisition_time = Date(2016, 3, 5);  // day 64 (leap year)
  images[2].acquisition_time = Date(2015, 9, 1);  // day 243
  auto pairs = SelectPairs(images, s.frame, s.box);
  ASSERT_EQ(pairs.size(), 3u);
  EXPECT_EQ(Key(pairs[0]), "A-B");
  EXPECT_EQ(Key(pairs[1]), "B-C");
  EXPECT_EQ(Key(pairs[2]), "A-C");
  EXPECT_NEAR(*pairs[0].date_gap_days, 5.0, 1e-9);
  EXPECT_NEAR(*pairs[1].date_gap_days, 179.0, 1e-9);
  EXPECT_NEAR(*pairs[2].date_gap_days, 365.2425 - 184.0, 1e-9);
  for (const auto& p : pairs) {
    EXPECT_EQ(p.missing_terms, 0);
    EXPECT_NEAR(*p.sun_difference_deg, 0.0, 1e-9);
    EXPECT_TRUE(p.notes.empty());
  }

  // Same dates: the sun decides. A and B see nearly the same sun, C a lower one.
  for (auto& im : images) im.acquisition_time = Date(2015, 6, 10);
  images[0].sun_azimuth_deg = 150, images[0].sun_elevation_deg = 50;
  images[1].sun_azimuth_deg = 152, images[1].sun_elevation_deg = 51;
  images[2].sun_azimuth_deg = 120, images[2].sun_elevation_deg = 30;
  pairs = SelectPairs(images, s.frame, s.box);
  ASSERT_EQ(pairs.size(), 3u);
  EXPECT_EQ(Key(pairs[0]), "A-B");
  const double cos_ab =
      std::sin(50 * kDeg) * std::sin(51 * kDeg) + std::cos(50 * kDeg) * std::cos(51 * kDeg) * std::cos(2 * kDeg);
  EXPECT_NEAR(*pairs[0].sun_difference_deg, std::acos(cos_ab) / kDeg, 1e-6);
  EXPECT_LT(*pairs[0].sun_difference_deg, *pairs[1].sun_difference_deg);
  EXPECT_LE(pairs[0].cost, pairs[1].cost);
  EXPECT_LE(pairs[1].cost, pairs[2].cost);

  // A date gap and a sun difference trade at the configured scales: 30 days weigh as 10 deg.
  EXPECT_NEAR(pairs[0].cost, *pairs[0].sun_difference_deg / kSunDifferenceScaleDeg, 1e-9);
}

TEST(Pairs, MissingTimeAndSunRankLastAndSaySo) {
  const SyntheticScene s;
  const std::vector<ViewSpec> specs = {{"A", 10, 0}, {"B", 10, 120}, {"C", 10, 240}, {"D", 12, 60}};
  auto images = Images(s, specs);
  images[0].acquisition_time = Date(2015, 3, 1);
  images[1].acquisition_time = Date(2015, 9, 1);  // half a year from A: a poor but complete pair
  images[0].sun_azimuth_deg = 150, images[0].sun_elevation_deg = 50;
  // B: time only, its sun computed from it. C: time and sun. D: nothing (real Pleiades delivery).
  images[2].acquisition_time = Date(2015, 3, 3);
  images[2].sun_azimuth_deg = 151, images[2].sun_elevation_deg = 51;
  PairSelectionOptions o;
  o.max_pairs = 100;
  const auto pairs = SelectPairs(images, s.frame, s.box, o);
  bool seen_missing = false;
  for (const auto& p : pairs) {
    const bool with_d = p.name_a == "D" || p.name_b == "D";
    EXPECT_EQ(p.missing_terms, with_d ? 2 : 0) << Key(p);
    if (with_d) {
      seen_missing = true;
      EXPECT_FALSE(p.date_gap_days.has_value());
      EXPECT_FALSE(p.sun_difference_deg.has_value());
      bool says = false;
      for (const auto& n : p.notes) says = says || n.find("D: no acquisition time") != std::string::npos;
      EXPECT_TRUE(says) << Key(p);
    } else {
      EXPECT_FALSE(seen_missing) << "a complete pair ranked after an incomplete one: " << Key(p);
    }
    if ((p.name_a == "B" || p.name_b == "B") && !with_d) {
      bool computed = false;
      for (const auto& n : p.notes)
        computed = computed || n.find("B: no sun angles in the metadata, computed") == 0;
      EXPECT_TRUE(computed) << Key(p);
      EXPECT_TRUE(p.sun_difference_deg.has_value());
    }
  }
  EXPECT_TRUE(seen_missing);
  EXPECT_EQ(Key(pairs[0]), "A-C");  // 2 days and 1.4 deg of sun apart
}

TEST(Pairs, AtMostMaxPairsTheBestOnes) {
  const SyntheticScene s;
  std::vector<ViewSpec> specs;
  for (int k = 0; k < 6; ++k) specs.push_back({std::string(1, char('A' + k)), 9, 60.0 * k});
  auto images = Images(s, specs);
  for (int k = 0; k < 6; ++k) images[k].acquisition_time = Date(2014 + k, 1 + 2 * k, 1);
  PairSelectionOptions o;
  o.max_pairs = 100;
  const auto all = SelectPairs(images, s.frame, s.box, o);
  EXPECT_GT(all.size(), 10u);
  const auto defaulted = SelectPairs(images, s.frame, s.box);
  EXPECT_EQ(defaulted.size(), std::size_t(kDefaultMaxPairs));
  o.max_pairs = 3;
  const auto best = SelectPairs(images, s.frame, s.box, o);
  ASSERT_EQ(best.size(), 3u);
  for (std::size_t k = 0; k < best.size(); ++k) EXPECT_EQ(Key(best[k]), Key(all[k]));
  for (std::size_t k = 1; k < all.size(); ++k) EXPECT_LE(all[k - 1].cost, all[k].cost);
}

TEST(Pairs, NoPairInRangeNamesTheAnglesFound) {
  const SyntheticScene s;
  const std::vector<ViewSpec> specs = {{"near1", 10, 0}, {"near2", 11, 5}, {"wide", 45, 180}};
  try {
    SelectPairs(Images(s, specs), s.frame, s.box);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("within [5, 30] deg"), std::string::npos) << m;
    for (const auto& [a, b] : {std::pair{0, 1}, std::pair{0, 2}, std::pair{1, 2}}) {
      const std::string key = specs[a].name + "-" + specs[b].name + " ";
      const auto at = m.find(key);
      ASSERT_NE(at, std::string::npos) << key << " in " << m;
      EXPECT_NEAR(std::stod(m.substr(at + key.size())), ExpectedAngle(specs[a], specs[b]), 0.1) << m;
    }
  }
}

TEST(Pairs, FewerThanTwoImagesOverTheTile) {
  const SyntheticScene s;
  auto images = Images(s, {{"A", 10, 0}, {"B", 15, 90}});
  images[1].rpc.col_offset += 1e5;  // B looks elsewhere: the tile centre falls far outside its image
  try {
    SelectPairs(images, s.frame, s.box);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("at least 2 images"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("not seeing it: B"), std::string::npos) << e.what();
  }
  EXPECT_THROW(SelectPairs({images[0]}, s.frame, s.box), Error);
}

TEST(Pairs, DayOfYearDistanceWrapsTheYear) {
  EXPECT_NEAR(DayOfYear(Date(2015, 1, 1, 0)), 0.0, 1e-12);
  EXPECT_NEAR(DayOfYear(Date(2016, 3, 1, 12)), 60.5, 1e-12);  // leap year
  EXPECT_NEAR(DayOfYearDistance(Date(2014, 12, 30, 0), Date(2015, 1, 2, 0)), 3.2425,
              1e-9);  // on the mean-year circle
  EXPECT_NEAR(DayOfYearDistance(Date(2014, 6, 1, 0), Date(2019, 6, 11, 0)), 10.0, 1e-9);
  EXPECT_LE(DayOfYearDistance(Date(2014, 1, 1), Date(2014, 7, 2)), 365.2425 / 2);
}

TEST(Pairs, OptionsCheckNamesTheKey) {
  PairSelectionOptions o;
  o.max_pairs = 0;
  try {
    o.Check();
    ADD_FAILURE() << "no error";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "max_pairs");
  }
  o = {};
  o.min_intersection_deg = 31;
  EXPECT_THROW(o.Check(), OptionError);
  o = {};
  o.date_gap_scale_days = 0;
  EXPECT_THROW(o.Check(), OptionError);
}

}  // namespace
}  // namespace satsplat::photogrammetry
