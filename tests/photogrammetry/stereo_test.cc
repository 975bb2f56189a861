#include "photogrammetry/stereo.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "dimap_delivery.h"
#include "synth_tile.h"
#include "test_util.h"
#include "util/error.h"

namespace satsplat::photogrammetry {
namespace {

const testing::SynthTile& Tile() {
  static const testing::SynthTile tile = testing::ReadSynthTile(testing::MakeSynthScene("stereo", "tiny", 5));
  return tile;
}

struct Score {
  double median = 0, mean = 0;
  std::size_t cells = 0;
};

// The fused DSM's measured cells (count > 0) against the truth DSM.
Score ScoreAgainstTruth(const testing::SynthTile& t, const StereoResult& r) {
  std::vector<double> errors;
  const DsmGrid& g = r.dsm.grid;
  for (int row = 0; row < g.dsm.height; ++row)
    for (int col = 0; col < g.dsm.width; ++col) {
      if (r.dsm.count[std::size_t(row) * g.dsm.width + col] == 0) continue;  // filled, not measured
      const double e = t.HeightErrorAt(Eigen::Vector3d(g.X(col), g.Y(row), g.dsm.at(0, row, col)), 0);
      if (std::isfinite(e)) errors.push_back(e);
    }
  Score s;
  s.cells = errors.size();
  if (errors.empty()) return s;
  std::sort(errors.begin(), errors.end());
  s.median = errors[errors.size() / 2];
  for (double e : errors) s.mean += e;
  s.mean /= double(errors.size());
  return s;
}

// RPCs biased by 2 px (synth --rpc-bias-px 2): after the adjustment the pairs agree again.
TEST(Stereo, TheBiasAdjustmentRestoresTheDsmOfBiasedRpcs) {
  const testing::SynthTile t = testing::ReadSynthTile(testing::MakeSynthScene("stereo_biased", "tiny", 5, 2.0));
  StereoOptions o;
  o.pairs.max_pairs = 4;
  const Score adjusted = ScoreAgainstTruth(t, RunStereo(t.dataset.images, t.frame, t.box, o));
  o.adjust_biases = false;
  const Score raw = ScoreAgainstTruth(t, RunStereo(t.dataset.images, t.frame, t.box, o));
  std::cerr << "biased tiny: adjusted median " << adjusted.median << " m mean " << adjusted.mean << " m ("
            << adjusted.cells << " cells), unadjusted median " << raw.median << " m mean " << raw.mean << " m ("
            << raw.cells << " cells)\n";
  // Biased pairs disagree, so the fusion keeps fewer cells and a worse median; adjusted, they agree again.
  EXPECT_LT(adjusted.median, 1.0);
  EXPECT_LT(adjusted.median, raw.median);
  EXPECT_GT(double(adjusted.cells), 1.3 * double(raw.cells));
}

// The whole chain on the tiny synthetic scene: the fused DSM's cells against the truth DSM, measured cells only.
TEST(Stereo, TheTinySceneFromItsImagesAlone) {
  const testing::SynthTile& t = Tile();
  StereoOptions o;
  o.pairs.max_pairs = 4;
  const StereoResult r = RunStereo(t.dataset.images, t.frame, t.box, o);
  ASSERT_FALSE(r.pairs.empty());
  const Score score = ScoreAgainstTruth(t, r);
  ASSERT_GT(score.cells, 1000u);
  std::cerr << "stereo on tiny: " << r.pairs.size() << " pairs, completeness " << r.dsm.stats.completeness
            << ", measured cells " << score.cells << ", median |dh| " << score.median << " m, mean " << score.mean
            << " m\n";
  EXPECT_GT(r.dsm.stats.completeness, 0.5);
  EXPECT_LT(score.median, 1.0);
  EXPECT_LT(score.mean, 2.5);
}

TEST(Stereo, IsDeterministic) {
  const testing::SynthTile& t = Tile();
  StereoOptions o;
  o.pairs.max_pairs = 2;
  const StereoResult a = RunStereo(t.dataset.images, t.frame, t.box, o);
  const StereoResult b = RunStereo(t.dataset.images, t.frame, t.box, o);
  EXPECT_EQ(a.dsm.grid.dsm.data, b.dsm.grid.dsm.data);
  EXPECT_EQ(a.dsm.count, b.dsm.count);
}

// The same scene delivered as Pleiades-like DIMAP products (JPEG 2000 tiles, blue-green-red band order, RPC
// documents with 1-based pixel centres, sun and time in the product documents): the same pairs and the same DSM.
TEST(Stereo, TheSceneDeliveredAsDimapProductsGivesTheSameDsm) {
  const testing::SynthTile& t = Tile();
  const std::filesystem::path delivery = testing::FreshDir("stereo", "dimap_delivery");
  testing::WriteAsDimapDelivery(t.dataset, delivery, 96);
  const io::Dataset dimap = io::ReadDataset(delivery);
  ASSERT_EQ(dimap.layout, io::DatasetLayout::kDimap);
  ASSERT_EQ(dimap.images.size(), t.dataset.images.size());
  StereoOptions o;
  o.pairs.max_pairs = 2;
  const StereoResult a = RunStereo(t.dataset.images, t.frame, t.box, o);
  const StereoResult b = RunStereo(dimap.images, t.frame, t.box, o);
  ASSERT_EQ(a.pairs.size(), b.pairs.size());
  for (std::size_t i = 0; i < a.pairs.size(); ++i) {
    EXPECT_EQ(a.pairs[i].left, b.pairs[i].left);
    EXPECT_EQ(a.pairs[i].right, b.pairs[i].right);
  }
  ASSERT_EQ(a.dsm.count.size(), b.dsm.count.size());
  std::size_t both = 0, either = 0;
  double worst = 0;
  for (std::size_t k = 0; k < a.dsm.count.size(); ++k) {
    const bool ma = a.dsm.count[k] > 0, mb = b.dsm.count[k] > 0;
    either += ma || mb;
    if (!(ma && mb)) continue;
    ++both;
    worst = std::max(worst, double(std::abs(a.dsm.grid.dsm.data[k] - b.dsm.grid.dsm.data[k])));
  }
  std::cerr << "DIMAP delivery: " << both << " cells measured in both of " << either << ", largest |dh| " << worst
            << " m\n";
  ASSERT_GT(both, 1000u);
  EXPECT_GT(double(both), 0.999 * double(either));
  EXPECT_LT(worst, 1e-3);
}

TEST(Stereo, TranslationCorrectionsFoldIntoTheRpc) {
  const geo::RpcModel& rpc = Tile().dataset.images.front().rpc;
  ImageCorrection c;
  c.t = Eigen::Vector2d(1.25, -0.5);
  const geo::RpcModel corrected = CorrectedRpc(rpc, c);
  const Eigen::Vector3d llh(rpc.lon_offset, rpc.lat_offset, rpc.alt_offset);
  const Eigen::Vector2d p = rpc.Project(llh);
  const Eigen::Vector2d q = corrected.Project(llh);
  EXPECT_NEAR((q - p - c.t).norm(), 0.0, 1e-9);
  c.A(0, 1) = 0.01;
  EXPECT_THROW(CorrectedRpc(rpc, c), Error);
}

}  // namespace
}  // namespace satsplat::photogrammetry
