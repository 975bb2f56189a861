#include "photogrammetry/coverage.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "synth_tile.h"
#include "util/error.h"

namespace satsplat::photogrammetry {
namespace {

// The largest rectangle of true cells by trying every rectangle: the plain reference.
long BruteForceLargest(const std::vector<char>& m, int rows, int cols) {
  long best = 0;
  for (int r0 = 0; r0 < rows; ++r0)
    for (int c0 = 0; c0 < cols; ++c0)
      for (int r1 = r0; r1 < rows; ++r1)
        for (int c1 = c0; c1 < cols; ++c1) {
          bool all = true;
          for (int r = r0; r <= r1 && all; ++r)
            for (int c = c0; c <= c1 && all; ++c) all = m[std::size_t(r) * cols + c] != 0;
          if (all) best = std::max(best, long(r1 - r0 + 1) * long(c1 - c0 + 1));
        }
  return best;
}

TEST(Coverage, LargestTrueRectangleMatchesTheBruteForceReference) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 300; ++trial) {
    const int rows = 1 + int(rng() % 8), cols = 1 + int(rng() % 9);
    const double p = 0.5 + 0.45 * double(rng() % 100) / 100.0;
    std::vector<char> m(std::size_t(rows) * cols);
    for (auto& v : m) v = std::uniform_real_distribution<double>(0, 1)(rng) < p;
    const CellRect r = LargestTrueRectangle(m, rows, cols);
    ASSERT_EQ(long(r.rows) * r.cols, BruteForceLargest(m, rows, cols)) << "trial " << trial;
    for (int rr = r.row0; rr < r.row0 + r.rows; ++rr)
      for (int cc = r.col0; cc < r.col0 + r.cols; ++cc) ASSERT_TRUE(m[std::size_t(rr) * cols + cc]);
  }
  EXPECT_EQ(LargestTrueRectangle(std::vector<char>(6, 0), 2, 3).rows, 0);
  EXPECT_THROW(LargestTrueRectangle(std::vector<char>(5, 1), 2, 3), Error);
}

const testing::SynthTile& Tiny() {
  static const testing::SynthTile tile = testing::ReadSynthTile(testing::MakeSynthScene("coverage", "tiny", 2));
  return tile;
}

// How many of the images see the UTM point (e, n) at height h inside the image (RPC convention).
int Seeing(const std::vector<io::SatImage>& images, const geo::UtmZone& zone, double e, double n, double h) {
  const geo::TileFrame utm(zone, Eigen::Vector3d::Zero());
  int k = 0;
  for (const auto& im : images) {
    const Eigen::Vector2d px = im.rpc.Project(utm.LonLatHFromTile({e, n, h}));
    k += px.x() >= -0.5 && px.y() >= -0.5 && px.x() <= im.width - 0.5 && px.y() <= im.height - 0.5;
  }
  return k;
}

TEST(Coverage, TheCommonAreaIsOnTheGridAndSeenByEnoughImagesAtBothHeights) {
  const auto& t = Tiny();
  const auto& images = t.dataset.images;
  const geo::UtmZone zone = t.frame.zone();
  const double lo = t.frame.origin().z() + t.box.min.z(), hi = t.frame.origin().z() + t.box.max.z();
  const int all = int(images.size());
  const auto box = CommonCoverage(images, zone, lo, hi, all, 0.5);
  ASSERT_TRUE(box.has_value());
  for (double v : {box->e0, box->n0, box->e1, box->n1}) EXPECT_NEAR(v / 0.5, std::round(v / 0.5), 1e-6) << v;
  for (int i = 0; i <= 10; ++i)
    for (int j = 0; j <= 10; ++j) {
      const double e = box->e0 + box->Width() * i / 10.0, n = box->n0 + box->Height() * j / 10.0;
      for (double h : {lo, hi}) ASSERT_EQ(Seeing(images, zone, e, n, h), all) << e << " " << n << " " << h;
    }
  // The synthetic images are cut around the scene: the area they all see holds most of the scene's AOI.
  const Eigen::Vector3d o = t.frame.origin();
  const double aoi = t.box.max.x() - t.box.min.x();
  EXPECT_GT(box->Width(), 0.8 * aoi);
  EXPECT_GT(box->Height(), 0.8 * aoi);
  EXPECT_LT(std::abs(0.5 * (box->e0 + box->e1) - o.x()), 0.5 * aoi);
  // Fewer images needed: no smaller; a wider height range: no larger; more images than there are: none.
  const auto two = CommonCoverage(images, zone, lo, hi, 2, 0.5);
  ASSERT_TRUE(two.has_value());
  EXPECT_GE(two->Width() * two->Height(), box->Width() * box->Height());
  const auto wide = CommonCoverage(images, zone, lo - 10, hi + 10, all, 0.5);
  ASSERT_TRUE(wide.has_value());
  EXPECT_LE(wide->Width() * wide->Height(), box->Width() * box->Height());
  EXPECT_FALSE(CommonCoverage(images, zone, lo, hi, all + 1, 0.5).has_value());
}

TEST(Coverage, HeightRangeFromTheMetadataOrTheRpcOffset) {
  std::vector<io::SatImage> images = Tiny().dataset.images;
  for (auto& im : images) im.min_alt_m.reset(), im.max_alt_m.reset();
  const io::HeightRange fallback = io::HeightRangeOf(images);
  EXPECT_FALSE(fallback.from_metadata);
  EXPECT_NEAR(fallback.hi - fallback.lo, 2 * io::kDefaultHeightHalfRangeM, 1e-9);
  images[0].min_alt_m = -20, images[0].max_alt_m = 30;
  images[1].min_alt_m = -25, images[1].max_alt_m = 10;
  const io::HeightRange meta = io::HeightRangeOf(images);
  EXPECT_TRUE(meta.from_metadata);
  EXPECT_EQ(meta.lo, -25);
  EXPECT_EQ(meta.hi, 30);
  EXPECT_THROW(io::HeightRangeOf({}), Error);
}

}  // namespace
}  // namespace satsplat::photogrammetry
