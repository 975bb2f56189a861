#include "eval/dsm_metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "dsm_scene.h"
#include "test_main.h"
#include "util/error.h"

namespace satsplat::eval {
namespace {
using testing::MakeScenePair;
using testing::PredAt;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// 64 m x 64 m boxes; margin for the default 5 m search at the given pixel size.
constexpr int kBoxPx05 = 128;
int Margin(double pixel_m) { return RequiredMarginPx({}, pixel_m, pixel_m); }

TEST(DsmMetrics, ShiftedGroundTruthIsRegisteredExactly) {
  // The check: ground truth shifted by (1.5 m, -1.0 m, +2.0 m).
  const DsmPair pair = MakeScenePair(kBoxPx05, kBoxPx05, 0.5, {1.5, -1.0, 2.0}, Margin(0.5));
  const DsmEvaluation ev = EvaluateDsm(pair, {});
  EXPECT_LT(ev.scene.mae_reg_m, 0.05);
  EXPECT_GT(ev.scene.mae_m, 1.0);
  EXPECT_NEAR(ev.scene.offset_m[0], 1.5, 0.05);
  EXPECT_NEAR(ev.scene.offset_m[1], -1.0, 0.05);
  EXPECT_NEAR(ev.scene.offset_m[2], 2.0, 0.02);
  // Pixel convention: +1.5 m east = +3 columns, -1.0 m north = +2 rows.
  EXPECT_NEAR(ev.scene.offset_px.u, 3.0, 0.1);
  EXPECT_NEAR(ev.scene.offset_px.v, 2.0, 0.1);
  EXPECT_GT(ev.scene.completeness, 0.99);
  EXPECT_LT(ev.scene.rmse_m, 0.1);
  EXPECT_EQ(ev.scene.evaluated_pixels, kBoxPx05 * kBoxPx05);
  ASSERT_EQ(ev.registered_error.size(), pair.gt.size());
}

TEST(DsmMetrics, SubPixelOffsetNeedsTheRefinement) {
  // At 0.4 m pixels the same offset is (3.75, 2.5) px: only the bilinear refinement reaches it.
  const double px = 0.4;
  const DsmPair pair = MakeScenePair(160, 160, px, {1.5, -1.0, 2.0}, Margin(px));
  const DsmEvaluation ev = EvaluateDsm(pair, {});
  EXPECT_LT(ev.scene.mae_reg_m, 0.05);
  EXPECT_NEAR(ev.scene.offset_m[0], 1.5, 0.05);
  EXPECT_NEAR(ev.scene.offset_m[1], -1.0, 0.05);
  EXPECT_NEAR(ev.scene.offset_m[2], 2.0, 0.05);
  DsmScoreOptions integer_only;
  integer_only.subpixel = false;
  const DsmEvaluation coarse = EvaluateDsm(pair, integer_only);
  EXPECT_DOUBLE_EQ(coarse.scene.offset_px.u, std::round(coarse.scene.offset_px.u));
  EXPECT_GT(coarse.scene.mae_reg_m, ev.scene.mae_reg_m + 0.05);
}

TEST(DsmMetrics, CoarseSearchFindsTheExhaustiveOptimum) {
  const double px = 0.4;
  DsmPair pair = MakeScenePair(160, 160, px, {-2.1, 1.3, 0.5}, Margin(px));
  for (int r = 20; r < 50; ++r)
    for (int c = 100; c < 140; ++c) PredAt(pair, r, c) += 30.0f;  // floaters
  DsmScoreOptions exhaustive, coarse;
  exhaustive.coarse_stride_px = 1;
  coarse.coarse_min_pixels = 0;  // force the coarse stage on this small box
  const DsmScore a = EvaluateDsm(pair, exhaustive).scene, b = EvaluateDsm(pair, coarse).scene;
  EXPECT_EQ(a.offset_px.u, b.offset_px.u);
  EXPECT_EQ(a.offset_px.v, b.offset_px.v);
  EXPECT_EQ(a.mae_reg_m, b.mae_reg_m);
  EXPECT_NEAR(b.offset_m[0], -2.1, 0.05);
  EXPECT_NEAR(b.offset_m[1], 1.3, 0.05);
  coarse.coarse_stride_px = 0;
  EXPECT_THROW(EvaluateDsm(pair, coarse), Error);
}

TEST(DsmMetrics, IdenticalDsmsScoreZeroAtZeroOffset) {
  const DsmPair pair = MakeScenePair(64, 64, 0.5, {0, 0, 0}, Margin(0.5));
  const DsmEvaluation ev = EvaluateDsm(pair, {});
  EXPECT_EQ(ev.scene.mae_reg_m, 0.0);
  EXPECT_EQ(ev.scene.mae_m, 0.0);
  EXPECT_EQ(ev.scene.offset_m[0], 0.0);
  EXPECT_EQ(ev.scene.offset_m[1], 0.0);
  EXPECT_EQ(ev.scene.offset_m[2], 0.0);
  EXPECT_EQ(ev.scene.completeness, 1.0);
  EXPECT_EQ(ev.dsmr.mae_m, 0.0);
}

TEST(DsmMetrics, ErrorsAreClippedAtTenMetres) {
  DsmPair pair = MakeScenePair(100, 100, 0.5, {0, 0, 0}, Margin(0.5));
  // Floaters 50 m up on a 20 x 25 px block: 5 % of the box.
  for (int r = 40; r < 60; ++r)
    for (int c = 10; c < 35; ++c) PredAt(pair, r, c) += 50.0f;
  const DsmEvaluation ev = EvaluateDsm(pair, {});
  EXPECT_NEAR(ev.scene.mae_reg_m, 0.05 * kDefaultErrorClipM, 1e-6);  // unclipped it would be 2.5 m
  EXPECT_NEAR(ev.scene.mae_m, 0.5, 1e-6);
  EXPECT_NEAR(ev.scene.rmse_m, std::sqrt(0.05 * 100.0), 1e-5);
  EXPECT_NEAR(ev.scene.offset_m[2], 0.0, 1e-6);
  EXPECT_NEAR(ev.scene.completeness, 0.95, 1e-9);
  EXPECT_NEAR(ev.scene.median_ae_m, 0.0, 1e-6);
  // The registered error map keeps the unclipped value.
  EXPECT_NEAR(ev.registered_error[50 * 100 + 20], 50.0, 1e-3);
  // A wider clip, a proportionally larger MAE; dsmr does not clip at all.
  DsmScoreOptions wide;
  wide.error_clip_m = 20;
  EXPECT_NEAR(EvaluateDsm(pair, wide).scene.mae_reg_m, 1.0, 1e-6);
  EXPECT_GT(ev.dsmr.mae_m, 2.0);
}

TEST(DsmMetrics, ClippedL1OffsetIgnoresOutliersTheMedianSees) {
  std::vector<float> work;
  // 45 % at 0, 10 % at 5, 45 % at 30: the plain median is 5, the clipped optimum is 0 (objective 5.0).
  std::vector<float> d;
  d.insert(d.end(), 45, 0.0f);
  d.insert(d.end(), 10, 5.0f);
  d.insert(d.end(), 45, 30.0f);
  const VerticalFit fit = FitClippedL1Offset(d, 10.0, work);
  EXPECT_DOUBLE_EQ(fit.dz, 0.0);
  EXPECT_NEAR(fit.mean_clipped_abs, 5.0, 1e-9);
  // Even count: midpoint of the middle values.
  EXPECT_DOUBLE_EQ(FitClippedL1Offset({1, 2, 3, 4}, 10.0, work).dz, -2.5);
  EXPECT_DOUBLE_EQ(FitClippedL1Offset({0, 0, 0, 0, 100}, 10.0, work).mean_clipped_abs, 2.0);
  EXPECT_THROW(FitClippedL1Offset({}, 10.0, work), Error);
}

TEST(DsmMetrics, ClippedL1OffsetIsNoWorseThanAnyOtherOffset) {
  std::mt19937_64 rng(satsplat::testing::TestSeed());
  std::normal_distribution<float> inlier(1.3f, 0.4f);
  std::uniform_real_distribution<float> outlier(-40.f, 40.f);
  std::vector<float> d, work;
  for (int i = 0; i < 2000; ++i) d.push_back(i % 3 == 0 ? outlier(rng) : inlier(rng));
  const VerticalFit fit = FitClippedL1Offset(d, 10.0, work);
  EXPECT_NEAR(fit.dz, -1.3, 0.1);
  for (double dz = -3; dz <= 1; dz += 0.01) {
    double sum = 0;
    for (const float x : d) sum += std::min(std::abs(double(x) + dz), 10.0);
    EXPECT_GE(sum / double(d.size()), fit.mean_clipped_abs - 1e-3) << dz;
  }
}

TEST(DsmMetrics, WaterIsMaskedOut) {
  DsmPair pair = MakeScenePair(80, 80, 0.5, {0, 0, 0}, Margin(0.5));
  pair.water.assign(pair.gt.size(), 0);
  for (int r = 0; r < 80; ++r)
    for (int c = 60; c < 80; ++c) {
      pair.water[static_cast<std::size_t>(r) * 80 + c] = 1;
      PredAt(pair, r, c) += 7.0f;  // water surfaces reconstruct badly
    }
  const DsmEvaluation masked = EvaluateDsm(pair, {});
  EXPECT_NEAR(masked.scene.mae_reg_m, 0.0, 1e-6);
  EXPECT_EQ(masked.scene.evaluated_pixels, 80 * 60);
  EXPECT_TRUE(std::isnan(masked.registered_error[79]));
  EXPECT_NEAR(masked.dsmr.mae_m, 0.0, 1e-6);
  pair.water.clear();
  const DsmEvaluation unmasked = EvaluateDsm(pair, {});
  EXPECT_NEAR(unmasked.scene.mae_reg_m, 0.25 * 7.0, 1e-5);
  EXPECT_EQ(unmasked.scene.evaluated_pixels, 80 * 80);
}

TEST(DsmMetrics, NodataInGroundTruthAndPredictionAndCompleteness) {
  DsmPair pair = MakeScenePair(80, 80, 0.5, {0, 0, 0}, Margin(0.5));
  for (int r = 0; r < 8; ++r)
    for (int c = 0; c < 80; ++c) pair.gt[static_cast<std::size_t>(r) * 80 + c] = kNaN;  // 10 % GT nodata
  for (int r = 40; r < 48; ++r)
    for (int c = 0; c < 80; ++c) PredAt(pair, r, c) = kNaN;  // a hole in the prediction: 640 px
  const DsmEvaluation ev = EvaluateDsm(pair, {});
  EXPECT_EQ(ev.scene.evaluated_pixels, 72 * 80);
  EXPECT_EQ(ev.scene.scored_pixels, 64 * 80);
  EXPECT_NEAR(ev.scene.mae_reg_m, 0.0, 1e-6);
  EXPECT_NEAR(ev.scene.completeness, 64.0 / 72.0, 1e-9);
  EXPECT_EQ(ev.dsmr.scored_pixels, 64 * 80);
}

TEST(DsmMetrics, CompletenessCountsErrorsUnderTheThreshold) {
  // Flat scene, errors in 8x8 blocks: 35 % +0.3, 35 % -0.3, 15 % +3, 15 % -3 m.
  DsmPair pair = MakeScenePair(80, 80, 0.5, {0, 0, 0}, Margin(0.5), [](double, double) { return 10.0; });
  const float pattern[20] = {0.3f, -0.3f, 0.3f, -0.3f, 0.3f, -0.3f, 0.3f, -0.3f, 0.3f, -0.3f,
                             0.3f, -0.3f, 0.3f, -0.3f, 3.f,  -3.f,  3.f,  -3.f,  3.f,  -3.f};
  for (int r = 0; r < 80; ++r)
    for (int c = 0; c < 80; ++c) PredAt(pair, r, c) += pattern[((r / 8) * 10 + c / 8) % 20];
  DsmScoreOptions o;
  o.subpixel = false;
  o.search_radius_m = 0;
  const DsmEvaluation ev = EvaluateDsm(pair, o);
  EXPECT_NEAR(ev.scene.completeness, 0.7, 1e-9);
  o.completeness_threshold_m = 5;
  EXPECT_NEAR(EvaluateDsm(pair, o).scene.completeness, 1.0, 1e-9);
  o.completeness_threshold_m = 0.1;
  EXPECT_LT(EvaluateDsm(pair, o).scene.completeness, 0.7);
}

TEST(DsmMetrics, BuildingsSubsetAtTheSceneOffsetOrItsOwn) {
  DsmPair pair = MakeScenePair(kBoxPx05, kBoxPx05, 0.5, {1.0, 0.5, -1.0}, Margin(0.5));
  // Every roof 1.2 m too low in the prediction (in the prediction's frame: shift the mask by the offset).
  std::int64_t roofs = 0;
  for (int r = -pair.margin_px; r < pair.height + pair.margin_px; ++r)
    for (int c = -pair.margin_px; c < pair.width + pair.margin_px; ++c) {
      if (testing::SceneBuilding((c + 0.5) * 0.5, -(r + 0.5) * 0.5)) {
        PredAt(pair, r, c) -= 1.2f;
        roofs += (r >= 0 && r < pair.height && c >= 0 && c < pair.width);
      }
    }
  ASSERT_GT(roofs, 1000);
  const DsmEvaluation ev = EvaluateDsm(pair, {});
  ASSERT_TRUE(ev.buildings);
  EXPECT_NEAR(ev.scene.offset_m[2], -1.0, 0.05);  // the roofs are a minority: they do not move dz
  EXPECT_NEAR(ev.buildings->mae_reg_m, 1.2, 0.1);
  EXPECT_EQ(ev.buildings->offset_m, ev.scene.offset_m);
  EXPECT_LT(ev.buildings->evaluated_pixels, ev.scene.evaluated_pixels);
  EXPECT_GT(ev.buildings->evaluated_pixels, 1000);
  EXPECT_LT(ev.buildings->completeness, 0.2);
  DsmScoreOptions own;
  own.buildings_own_offset = true;
  const DsmEvaluation ev_own = EvaluateDsm(pair, own);
  EXPECT_LT(ev_own.buildings->mae_reg_m, 0.15);
  EXPECT_NEAR(ev_own.buildings->offset_m[2], 0.2, 0.1);
  // Without a building mask there is no subset.
  pair.building.clear();
  EXPECT_FALSE(EvaluateDsm(pair, {}).buildings);
}

TEST(DsmMetrics, NearBuildingMaskIsTheBandWithinTheRadius) {
  // One building pixel in the middle of a 21 x 21 grid of 0.5 m pixels, and a 2 x 2 block in a corner.
  const int w = 21, h = 21;
  std::vector<std::uint8_t> b(w * h, 0);
  b[10 * w + 10] = 1;
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 2; ++c) b[r * w + c] = 1;
  const auto near = NearBuildingMask(b, w, h, 0.5, 0.5, 1.5);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      double d2 = 1e30;  // brute force: squared distance to the nearest building pixel
      for (int rr = 0; rr < h; ++rr)
        for (int cc = 0; cc < w; ++cc)
          if (b[rr * w + cc]) d2 = std::min(d2, 0.25 * ((r - rr) * (r - rr) + (c - cc) * (c - cc)));
      const bool expected = !b[r * w + c] && d2 <= 1.5 * 1.5;
      EXPECT_EQ(near[r * w + c] != 0, expected) << r << ", " << c;
    }
  EXPECT_TRUE(NearBuildingMask({}, w, h, 0.5, 0.5, 1.5).empty());
  EXPECT_THROW(NearBuildingMask(std::vector<std::uint8_t>(5, 0), w, h, 0.5, 0.5, 1.5), Error);
}

TEST(DsmMetrics, NearBuildingAndOpenSubsetsWithSignedBias) {
  DsmPair pair = MakeScenePair(kBoxPx05, kBoxPx05, 0.5, {0.0, 0.0, 0.0}, Margin(0.5));
  // The ground within 2 m of a building 1.5 m too high (a smeared facade); everything else exact.
  const auto near = NearBuildingMask(pair.building, pair.width, pair.height, 0.5, 0.5, 2.0);
  std::int64_t raised = 0;
  for (int r = 0; r < pair.height; ++r)
    for (int c = 0; c < pair.width; ++c)
      if (near[std::size_t(r) * pair.width + c]) {
        PredAt(pair, r, c) += 1.5f;
        ++raised;
      }
  ASSERT_GT(raised, 200);
  DsmScoreOptions o;
  o.near_building_m = 2.0;
  o.search_radius_m = 0;  // keep the offset at zero: the subsets are then exactly known
  o.subpixel = false;
  const DsmEvaluation ev = EvaluateDsm(pair, o);
  ASSERT_TRUE(ev.near_buildings && ev.open_ground && ev.buildings);
  EXPECT_EQ(ev.near_buildings->evaluated_pixels, raised);
  EXPECT_EQ(ev.near_buildings->evaluated_pixels + ev.open_ground->evaluated_pixels +
                ev.buildings->evaluated_pixels,
            ev.scene.evaluated_pixels);
  const double dz = ev.scene.offset_m[2];
  EXPECT_NEAR(ev.near_buildings->bias_m, 1.5 + dz, 1e-4);
  EXPECT_NEAR(ev.open_ground->bias_m, dz, 1e-4);
  EXPECT_NEAR(ev.open_ground->mae_reg_m, std::abs(dz), 1e-4);
  // 0 switches the subsets off; a negative band is an error.
  o.near_building_m = 0;
  EXPECT_FALSE(EvaluateDsm(pair, o).near_buildings);
  o.near_building_m = -1;
  EXPECT_THROW(EvaluateDsm(pair, o), Error);
}

TEST(DsmMetrics, DsmrScoreMatchesIntegerShiftsWithMeanOffset) {
  // Integer pixel offset (2, -3) px at 0.5 m: dsmr's NCC finds it and dz is the mean difference.
  const DsmPair pair = MakeScenePair(kBoxPx05, kBoxPx05, 0.5, {1.0, 1.5, 3.0}, Margin(0.5));
  const DsmrScore d = EvaluateDsm(pair, {}).dsmr;
  EXPECT_DOUBLE_EQ(d.offset_px.u, 2.0);
  EXPECT_DOUBLE_EQ(d.offset_px.v, -3.0);
  EXPECT_NEAR(d.offset_m[0], 1.0, 1e-9);
  EXPECT_NEAR(d.offset_m[1], 1.5, 1e-9);
  EXPECT_NEAR(d.offset_m[2], 3.0, 1e-4);
  EXPECT_LT(d.mae_m, 1e-4);
  // dsmr crops the prediction to the box: shifted pixels at the border are not scored.
  EXPECT_EQ(d.scored_pixels, (kBoxPx05 - 2) * (kBoxPx05 - 3));
}

TEST(DsmMetrics, DsmrPyramidFindsLargeShifts) {
  // 240 px (two pyramid levels): an 8 px shift is outside the +-5 px search of the fine level alone.
  const DsmPair pair = MakeScenePair(240, 240, 0.25, {2.0, 0.0, 0.0}, 2, [](double x, double y) {
    return 10 * std::sin(x / 3.0) * std::cos(y / 4.0) + 0.3 * x;
  });
  const DsmrScore d = ScoreDsmr(pair);
  EXPECT_DOUBLE_EQ(d.offset_px.u, 8.0);
  EXPECT_DOUBLE_EQ(d.offset_px.v, 0.0);
}

TEST(DsmMetrics, BadInputsAreErrors) {
  DsmPair pair = MakeScenePair(32, 32, 0.5, {0, 0, 0}, Margin(0.5));
  DsmScoreOptions o;
  o.error_clip_m = 0;
  EXPECT_THROW(EvaluateDsm(pair, o), Error);
  o = {};
  o.search_radius_m = -1;
  EXPECT_THROW(EvaluateDsm(pair, o), Error);
  o = {};
  o.completeness_threshold_m = 0;
  EXPECT_THROW(EvaluateDsm(pair, o), Error);
  o = {};
  o.subpixel_step_px = 0;
  EXPECT_THROW(EvaluateDsm(pair, o), Error);
  o.subpixel_step_px = 0.75;
  EXPECT_THROW(EvaluateDsm(pair, o), Error);
  o = {};
  o.search_radius_m = 20;  // needs a larger margin than the pair has
  EXPECT_THROW(EvaluateDsm(pair, o), Error);
  DsmPair wrong = pair;
  wrong.pred.pop_back();
  EXPECT_THROW(EvaluateDsm(wrong, {}), Error);
  DsmPair no_gt = pair;
  std::fill(no_gt.gt.begin(), no_gt.gt.end(), kNaN);
  EXPECT_THROW(EvaluateDsm(no_gt, {}), Error);
  DsmPair no_pred = pair;
  std::fill(no_pred.pred.begin(), no_pred.pred.end(), kNaN);
  EXPECT_THROW(EvaluateDsm(no_pred, {}), Error);
  DsmPair all_water = pair;
  all_water.water.assign(pair.gt.size(), 1);
  EXPECT_THROW(EvaluateDsm(all_water, {}), Error);
}

}  // namespace
}  // namespace satsplat::eval
