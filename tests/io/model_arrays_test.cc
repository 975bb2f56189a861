#include "io/model_arrays.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "test_main.h"
#include "test_util.h"
#include "util/error.h"
#include "util/rng.h"

namespace satsplat::io {
namespace {

std::vector<splat::Radiometry> RandomRadiometry(int images, Rng* rng) {
  std::vector<splat::Radiometry> out;
  for (int j = 0; j < images; ++j) {
    splat::Radiometry r;
    for (int a = 0; a < 3; ++a) {
      for (int b = 0; b < 3; ++b) r.gain(a, b) = rng->Uniform(-1, 2);
      r.bias(a) = rng->Uniform(-0.1, 0.1);
      r.ambient(a) = rng->Uniform(0, 1);
    }
    out.push_back(r);
  }
  return out;
}

// The layout of docs/formats.md: gain[m][r][c] = C(r, c), bias[m][k], ambient[m][k], offsets[m] = (col, row).
TEST(ModelArrays, ImageParametersHaveTheSchemasLayout) {
  Rng rng(satsplat::testing::TestSeed());
  const std::vector<splat::Radiometry> radiometry = RandomRadiometry(3, &rng);
  const std::vector<Eigen::Vector2d> offsets{{0.5, -1.5}, {2, 3}, {-0.25, 0.125}};
  const ArraysByName<double> a = FlattenImageParameters(radiometry, offsets);
  ASSERT_EQ(a.size(), kImageParameterDatasets.size());
  EXPECT_EQ(a.at(kGainDataset).dims, (std::vector<std::int64_t>{3, 3, 3}));
  EXPECT_EQ(a.at(kBiasDataset).dims, (std::vector<std::int64_t>{3, 3}));
  EXPECT_EQ(a.at(kAmbientDataset).dims, (std::vector<std::int64_t>{3, 3}));
  EXPECT_EQ(a.at(kCameraOffsetsDataset).dims, (std::vector<std::int64_t>{3, 2}));
  for (std::size_t m = 0; m < 3; ++m) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c)
        EXPECT_EQ(a.at(kGainDataset).values[m * 9 + r * 3 + c], radiometry[m].gain(r, c));
      EXPECT_EQ(a.at(kBiasDataset).values[m * 3 + r], radiometry[m].bias(r));
      EXPECT_EQ(a.at(kAmbientDataset).values[m * 3 + r], radiometry[m].ambient(r));
    }
    EXPECT_EQ(a.at(kCameraOffsetsDataset).values[m * 2], offsets[m].x());
    EXPECT_EQ(a.at(kCameraOffsetsDataset).values[m * 2 + 1], offsets[m].y());
  }
}

TEST(ModelArrays, ImageParametersRoundTripExactly) {
  Rng rng(satsplat::testing::TestSeed());
  for (const int images : {0, 1, 5}) {
    const std::vector<splat::Radiometry> radiometry = RandomRadiometry(images, &rng);
    std::vector<Eigen::Vector2d> offsets;
    for (int j = 0; j < images; ++j) offsets.emplace_back(rng.Uniform(-3, 3), rng.Uniform(-3, 3));
    std::vector<splat::Radiometry> back_radiometry(2);  // replaced, not appended to
    std::vector<Eigen::Vector2d> back_offsets(7);
    UnflattenImageParameters(FlattenImageParameters(radiometry, offsets), "x.h5", &back_radiometry, &back_offsets);
    ASSERT_EQ(back_radiometry.size(), std::size_t(images));
    ASSERT_EQ(back_offsets.size(), std::size_t(images));
    for (std::size_t j = 0; j < std::size_t(images); ++j) {
      EXPECT_EQ(back_radiometry[j].gain, radiometry[j].gain);
      EXPECT_EQ(back_radiometry[j].bias, radiometry[j].bias);
      EXPECT_EQ(back_radiometry[j].ambient, radiometry[j].ambient);
      EXPECT_EQ(back_offsets[j], offsets[j]);
    }
  }
}

TEST(ModelArrays, ImageParametersBadInputs) {
  Rng rng(satsplat::testing::TestSeed());
  const std::vector<splat::Radiometry> radiometry = RandomRadiometry(2, &rng);
  EXPECT_THROW(FlattenImageParameters(radiometry, {Eigen::Vector2d::Zero()}), Error);
  const ArraysByName<double> good = FlattenImageParameters(radiometry, {{0, 0}, {1, 1}});
  std::vector<splat::Radiometry> r;
  std::vector<Eigen::Vector2d> o;
  auto missing = good;
  missing.erase(kAmbientDataset);
  EXPECT_EQ(testing::FileErrorOf([&] { UnflattenImageParameters(missing, "ck.h5", &r, &o); }),
            "ck.h5: no array 'images/radiometry/ambient'");
  auto short_offsets = good;
  short_offsets[kCameraOffsetsDataset] = Hdf5Array<double>{{1, 2}, {0, 0}};
  EXPECT_EQ(testing::FileErrorOf([&] { UnflattenImageParameters(short_offsets, "ck.h5", &r, &o); }),
            "ck.h5: inconsistent lengths: dataset 'images/camera_offsets_px' has 1 rows but "
            "'images/radiometry/gain' has 2");
  auto flat_gain = good;
  flat_gain[kGainDataset].dims = {2, 9};
  EXPECT_EQ(testing::FileErrorOf([&] { UnflattenImageParameters(flat_gain, "ck.h5", &r, &o); }),
            "ck.h5: dataset 'images/radiometry/gain' has shape [2, 9], expected 3 dimensions");
}

template <typename T>
void ExpectSurfelsRoundTrip() {
  Rng rng(satsplat::testing::TestSeed());
  splat::Surfels<float> s(11, 4);
  for (int i = 0; i < s.size(); ++i) {
    for (int k = 0; k < 3; ++k) s.means_in_tile(i, k) = float(rng.Uniform(-128, 128));
    for (int k = 0; k < 4; ++k) s.quats(i, k) = float(rng.Uniform(-2, 2));
    for (int k = 0; k < 2; ++k) s.log_scales(i, k) = float(rng.Uniform(-4, 1));
    s.opacity_logits(i) = float(rng.Uniform(-6, 6));
    for (int c = 0; c < s.channels(); ++c) s.features(i, c) = float(rng.Uniform(0, 1));
  }
  const ArraysByName<T> a = FlattenSurfels<T>(s);
  ASSERT_EQ(a.size(), kSurfelDatasets.size());
  EXPECT_EQ(a.at(kFeaturesDataset).dims, (std::vector<std::int64_t>{11, 4}));
  EXPECT_EQ(a.at(kOpacityLogitsDataset).dims, (std::vector<std::int64_t>{11}));
  EXPECT_EQ(a.at(kQuatsDataset).values[4 * 3 + 2], T(s.quats(3, 2)));  // row-major
  const splat::Surfels<float> back = UnflattenSurfels(a, "m.h5");
  ASSERT_EQ(back.size(), s.size());
  ASSERT_EQ(back.channels(), s.channels());
  EXPECT_EQ(back.means_in_tile, s.means_in_tile);
  EXPECT_EQ(back.quats, s.quats);
  EXPECT_EQ(back.log_scales, s.log_scales);
  EXPECT_EQ(back.opacity_logits, s.opacity_logits);
  EXPECT_EQ(back.features, s.features);

  auto short_quats = a;
  short_quats[kQuatsDataset] = Hdf5Array<T>{{1, 4}, {1, 0, 0, 0}};
  EXPECT_EQ(testing::FileErrorOf([&] { UnflattenSurfels(short_quats, "m.h5"); }),
            "m.h5: inconsistent lengths: dataset 'surfels/quats' has 1 rows but 'surfels/means_in_tile' has 11");
  auto torn = a;
  torn[kFeaturesDataset].values.pop_back();
  EXPECT_EQ(testing::FileErrorOf([&] { UnflattenSurfels(torn, "m.h5"); }),
            "m.h5: array 'surfels/features' has 43 values for dimensions [11, 4]");
}

TEST(ModelArrays, SurfelsRoundTripExactlyAsFloatAndDouble) {
  ExpectSurfelsRoundTrip<float>();
  ExpectSurfelsRoundTrip<double>();
}

}  // namespace
}  // namespace satsplat::io
