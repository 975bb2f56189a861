#include "photogrammetry/fusion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>
#include <set>
#include <utility>

#include "geo/frame.h"
#include "test_main.h"
#include "test_util.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {
namespace {

// A 20 x 10 m box: 40 x 20 cells of 0.5 m.
const Eigen::AlignedBox2d kBox(Eigen::Vector2d(0, 0), Eigen::Vector2d(20, 10));
constexpr int kCols = 40, kRows = 20;
constexpr double kG = 0.5;

double Ground(double x, double y) { return 10.0 + 0.1 * x - 0.05 * y; }

std::size_t Index(int row, int col) { return std::size_t(row) * kCols + std::size_t(col); }

// Two points per cell (jittered inside it) where `has(row, col)`, at Ground + offset(row, col).
PairPoints Points(const std::string& name, const std::function<double(int, int)>& offset,
                  const std::function<bool(int, int)>& has, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.05, 0.45);
  PairPoints p{name, {}};
  for (int r = 0; r < kRows; ++r)
    for (int c = 0; c < kCols; ++c) {
      if (!has(r, c)) continue;
      for (int k = 0; k < 2; ++k) {
        const double x = c * kG + u(rng), y = 10.0 - (r * kG + u(rng));
        // The two points of a cell average to the height at the cell centre (the slope is linear).
        const double xc = (c + 0.5) * kG, yc = 10.0 - (r + 0.5) * kG;
        const double z = Ground(xc, yc) + offset(r, c) + (k == 0 ? 0.05 : -0.05);
        p.points.emplace_back(x, y, z);
      }
    }
  return p;
}

bool All(int, int) { return true; }

// Binning: each cell the mean of its own points, so that the values below are exact.
FusionOptions Binning() {
  FusionOptions o;
  o.search_radius_m = 0;
  return o;
}

double Truth(int r, int c) { return Ground((c + 0.5) * kG, 10.0 - (r + 0.5) * kG); }

TEST(FuseDsm, GridFollowsTheDsmExportConvention) {
  PairPoints a{"a", {{0.26, 9.74, 1.0}, {19.99, 0.01, 2.0}, {20.01, 5.0, 9.0}, {-0.01, 5.0, 9.0}}};
  FusionOptions o = Binning();
  o.min_pairs = 1;
  o.fill_small_holes = o.fill_large_holes = false;
  o.min_blob_cells = 0;
  const FusedDsm f = FuseDsm({a}, kBox, o);
  EXPECT_EQ(f.grid.dsm.width, kCols);
  EXPECT_EQ(f.grid.dsm.height, kRows);
  EXPECT_DOUBLE_EQ(f.grid.x0, 0.25);
  EXPECT_DOUBLE_EQ(f.grid.y0, 9.75);
  EXPECT_FLOAT_EQ(f.grid.dsm.at(0, 0, 0), 1.0f);
  EXPECT_FLOAT_EQ(f.grid.dsm.at(0, kRows - 1, kCols - 1), 2.0f);
  EXPECT_EQ(f.stats.pair_points[0], 2);  // the two outside the box are dropped
  EXPECT_EQ(f.stats.measured_cells, 2);
  EXPECT_EQ(f.stats.unfilled_cells, kCols * kRows - 2);
  EXPECT_FALSE(f.grid.Valid(0, 1));
  ASSERT_TRUE(f.grid.nodata.has_value());
  EXPECT_EQ(f.grid.dsm.at(0, 0, 1), kFusedDsmNodata);
}

TEST(FuseDsm, MedianOfAgreeingPairsRejectsAnOutlierPair) {
  const std::vector<PairPoints> pairs = {Points(
                                             "a", [](int, int) { return 0.1; }, All, 1),
                                         Points(
                                             "b", [](int, int) { return -0.1; }, All, 2),
                                         Points(
                                             "outlier", [](int, int) { return 10.0; }, All, 3)};
  const FusedDsm f = FuseDsm(pairs, kBox, Binning());
  double worst = 0;
  for (int r = 0; r < kRows; ++r)
    for (int c = 0; c < kCols; ++c) {
      ASSERT_EQ(f.count[Index(r, c)], 2) << r << " " << c;
      worst = std::max(worst, std::abs(f.grid.dsm.at(0, r, c) - Truth(r, c)));
    }
  EXPECT_LT(worst, 1e-3);  // a mean over the three would be 3.3 m off, the plain median 0.1 m
  EXPECT_EQ(f.stats.measured_cells, kCols * kRows);
  EXPECT_DOUBLE_EQ(f.stats.completeness, 1.0);
  EXPECT_EQ(f.stats.pair_cells, (std::vector<std::int64_t>{800, 800, 800}));
  EXPECT_TRUE(f.warnings.empty());
}

TEST(FuseDsm, CellsOfOnePairAreDroppedUnlessThereIsOnlyOnePair) {
  // Pair b misses a 6 x 6 cell square; two pairs that disagree by 5 m elsewhere in a 2 x 2 square.
  const auto in_square = [](int r, int c) { return r >= 4 && r < 10 && c >= 10 && c < 16; };
  const auto in_disagree = [](int r, int c) { return r >= 14 && r < 16 && c >= 30 && c < 32; };
  const std::vector<PairPoints> pairs = {Points(
                                             "a", [](int, int) { return 0.0; }, All, 1),
                                         Points(
                                             "b", [&](int r, int c) { return in_disagree(r, c) ? 7.0 : 0.0; },
                                             [&](int r, int c) { return !in_square(r, c); }, 2)};
  FusionOptions o = Binning();
  o.fill_small_holes = o.fill_large_holes = false;
  o.min_blob_cells = 0;  // b's 7 m square would be a blob alone
  const FusedDsm f = FuseDsm(pairs, kBox, o);
  for (int r = 0; r < kRows; ++r)
    for (int c = 0; c < kCols; ++c) {
      const bool dropped = in_square(r, c) || in_disagree(r, c);
      EXPECT_EQ(f.grid.Valid(r, c), !dropped) << r << " " << c;
      EXPECT_EQ(f.count[Index(r, c)], dropped ? 0 : 2) << r << " " << c;
    }
  EXPECT_EQ(f.stats.rejected_disagree, 36 + 4);
  EXPECT_EQ(f.stats.min_pairs_used, 2);
  EXPECT_DOUBLE_EQ(f.stats.completeness, (800.0 - 40.0) / 800.0);

  // One pair alone: its cells are accepted, and the result says so.
  const FusedDsm single = FuseDsm({pairs[1]}, kBox, o);
  EXPECT_EQ(single.stats.min_pairs_used, 1);
  EXPECT_EQ(single.stats.measured_cells, 800 - 36);
  ASSERT_EQ(single.warnings.size(), 1u);
  EXPECT_NE(single.warnings[0].find("only one pair"), std::string::npos);
}

TEST(FuseDsm, SmallBlobsAreRemovedAndRefilledBuildingsKept) {
  // A 2 x 2 cell spike 20 m up (both pairs agree on it) and an 8 x 8 cell building 20 m up.
  const auto spike = [](int r, int c) { return r >= 3 && r < 5 && c >= 5 && c < 7; };
  const auto building = [](int r, int c) { return r >= 8 && r < 16 && c >= 20 && c < 28; };
  const auto offset = [&](int r, int c) { return spike(r, c) || building(r, c) ? 20.0 : 0.0; };
  const std::vector<PairPoints> pairs = {Points("a", offset, All, 1), Points("b", offset, All, 2)};
  const FusedDsm f = FuseDsm(pairs, kBox, Binning());
  EXPECT_EQ(f.stats.blob_removed_cells, 4);
  EXPECT_EQ(f.stats.small_hole_cells, 4);
  EXPECT_EQ(f.stats.large_hole_cells, 0);
  for (int r = 0; r < kRows; ++r)
    for (int c = 0; c < kCols; ++c) {
      ASSERT_TRUE(f.grid.Valid(r, c));
      if (spike(r, c)) {
        EXPECT_EQ(f.count[Index(r, c)], 0);
        EXPECT_NEAR(f.grid.dsm.at(0, r, c), Truth(r, c), 0.3);  // from the ground rim
      } else {
        EXPECT_EQ(f.count[Index(r, c)], 2);
        EXPECT_NEAR(f.grid.dsm.at(0, r, c), Truth(r, c) + offset(r, c), 1e-3);
      }
    }
  EXPECT_DOUBLE_EQ(f.stats.completeness, (800.0 - 4.0) / 800.0);
}

TEST(FuseDsm, HolesAreFilledAndMarkedInTheCountLayer) {
  // No pair sees a 3 x 3 square (small hole) and an 8 x 5 rectangle (large hole).
  const auto small = [](int r, int c) { return r >= 2 && r < 5 && c >= 2 && c < 5; };
  const auto large = [](int r, int c) { return r >= 10 && r < 15 && c >= 20 && c < 28; };
  const auto has = [&](int r, int c) { return !small(r, c) && !large(r, c); };
  const std::vector<PairPoints> pairs = {Points(
                                             "a", [](int, int) { return 0.0; }, has, 1),
                                         Points(
                                             "b", [](int, int) { return 0.0; }, has, 2),
                                         Points(
                                             "c", [](int, int) { return 0.0; }, has, 3)};
  const FusedDsm f = FuseDsm(pairs, kBox, Binning());
  EXPECT_EQ(f.stats.small_hole_cells, 9);
  EXPECT_EQ(f.stats.large_hole_cells, 40);
  EXPECT_EQ(f.stats.unfilled_cells, 0);
  EXPECT_EQ(f.stats.measured_cells, 800 - 49);
  EXPECT_DOUBLE_EQ(f.stats.completeness, (800.0 - 49.0) / 800.0);
  for (int r = 0; r < kRows; ++r)
    for (int c = 0; c < kCols; ++c) {
      ASSERT_TRUE(f.grid.Valid(r, c));
      EXPECT_EQ(f.count[Index(r, c)], has(r, c) ? 3 : 0) << r << " " << c;
      EXPECT_NEAR(f.grid.dsm.at(0, r, c), Truth(r, c), 0.5);  // the ground plane, also across the holes
    }
  // Without filling the large holes they stay no data; the small one is still filled.
  FusionOptions o = Binning();
  o.fill_large_holes = false;
  const FusedDsm g = FuseDsm(pairs, kBox, o);
  EXPECT_EQ(g.stats.large_hole_cells, 0);
  EXPECT_EQ(g.stats.unfilled_cells, 40);
  EXPECT_TRUE(g.grid.Valid(3, 3));
  EXPECT_FALSE(g.grid.Valid(12, 24));
  EXPECT_DOUBLE_EQ(g.stats.completeness, f.stats.completeness);
}

TEST(FuseDsm, WritesAGeoTiffThatReadsBackOnTheSameGrid) {
  const std::vector<PairPoints> pairs = {Points(
                                             "a", [](int, int) { return 0.0; }, All, 1),
                                         Points(
                                             "b", [](int, int) { return 0.0; }, All, 2)};
  const FusedDsm f = FuseDsm(pairs, kBox, Binning());
  const geo::TileFrame frame(geo::UtmZone{17, true}, Eigen::Vector3d(436500.0, 3354000.0, 25.0));
  const auto dir = testing::FreshDir("FuseDsm", "WritesAGeoTiff");
  WriteFusedDsm(f, frame, dir / "dsm.tif", dir / "count.tif");
  const DsmGrid back = ReadDsmInTileFrame(dir / "dsm.tif", frame);
  EXPECT_EQ(back.dsm.width, kCols);
  EXPECT_EQ(back.dsm.height, kRows);
  EXPECT_NEAR(back.x0, f.grid.x0, 1e-6);
  EXPECT_NEAR(back.y0, f.grid.y0, 1e-6);
  EXPECT_NEAR(back.dsm.at(0, 7, 9), f.grid.dsm.at(0, 7, 9), 1e-3);
  const io::RasterFile count(dir / "count.tif");
  EXPECT_EQ(count.sample_type(), io::SampleType::kByte);
  EXPECT_EQ(count.Read().at(0, 7, 9), 2.0f);
}

TEST(FuseDsm, SearchRadiusGivesEveryCellAValueFromSparsePoints) {
  // One point every 0.7 m on a plane: binning leaves about half the 0.5 m cells empty, a one-cell Gaussian
  // search none (every cell centre is within 0.5 m of a point of a or b), and a plane stays a plane.
  PairPoints a{"a", {}}, b{"b", {}};
  for (double y = -0.3; y < 10.4; y += 0.7)
    for (double x = -0.3; x < 20.4; x += 0.7) {
      a.points.emplace_back(x, y, Ground(x, y));
      b.points.emplace_back(x + 0.1, y - 0.1, Ground(x + 0.1, y - 0.1));
    }
  FusionOptions o;
  o.fill_small_holes = o.fill_large_holes = false;
  const FusedDsm f = FuseDsm({a, b}, kBox, o);
  const FusedDsm binned = FuseDsm({a, b}, kBox, [] {
    FusionOptions ob = Binning();
    ob.fill_small_holes = ob.fill_large_holes = false;
    return ob;
  }());
  EXPECT_EQ(f.stats.measured_cells, 800);
  EXPECT_LT(binned.stats.completeness, 0.8);
  for (int r = 0; r < kRows; ++r)
    for (int c = 0; c < kCols; ++c) {
      // The weighted centroid of a cell's points is within the 0.5 m radius of its centre: at most 0.056 m of
      // height on this plane (gradient 0.112).
      EXPECT_NEAR(f.grid.dsm.at(0, r, c), Truth(r, c), 0.06) << r << " " << c;
    }
}

TEST(FuseDsm, BadInputs) {
  EXPECT_THROW(FuseDsm({}, kBox), Error);
  EXPECT_THROW(FuseDsm({PairPoints{}}, Eigen::AlignedBox2d(Eigen::Vector2d(0, 0), Eigen::Vector2d(0.1, 5))),
               Error);
  FusionOptions o = Binning();
  o.agree_m = 0;
  EXPECT_THROW(o.Check(), OptionError);
  o = {};
  o.min_pairs = 0;
  EXPECT_THROW(FuseDsm({PairPoints{}}, kBox, o), OptionError);
}

}  // namespace
}  // namespace satsplat::photogrammetry
