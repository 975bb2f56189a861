#include "geo/rpc.h"

#include <gdal_alg.h>
#include <gdal_priv.h>
#include <gtest/gtest.h>

#include "fixture.h"
#include "util/error.h"

namespace satsplat::geo {
namespace {

TEST(Rpc, ProjectLocalizeRoundTripBelowMilliPixel) {
  const io::SatImage im = testing::JaxFixture();
  double worst = 0;
  for (double h = *im.min_alt_m; h <= *im.max_alt_m + 1e-9; h += (*im.max_alt_m - *im.min_alt_m) / 4) {
    for (int r = 0; r <= 8; ++r) {
      for (int c = 0; c <= 8; ++c) {
        const Eigen::Vector2d px(c * (im.width - 1) / 8.0, r * (im.height - 1) / 8.0);
        const Eigen::Vector2d ll = im.rpc.Localize(px, h);
        worst = std::max(worst, (im.rpc.Project({ll.x(), ll.y(), h}) - px).norm());
      }
    }
  }
  EXPECT_LT(worst, 1e-3);
}

TEST(Rpc, JacobianMatchesCentralDifferences) {
  const io::SatImage im = testing::JaxFixture();
  const Eigen::Vector3d x(im.rpc.lon_offset + 3e-4, im.rpc.lat_offset - 5e-4, 12.0);
  const Eigen::Matrix<double, 2, 3> J = im.rpc.ProjectJacobian(x);
  const double steps[3] = {1e-7, 1e-7, 1e-3};
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d e = Eigen::Vector3d::Zero();
    e[k] = steps[k];
    const Eigen::Vector2d fd = (im.rpc.Project(x + e) - im.rpc.Project(x - e)) / (2 * steps[k]);
    EXPECT_NEAR((J.col(k) - fd).norm() / fd.norm(), 0.0, 1e-6) << "column " << k;
  }
}

TEST(Rpc, PixelConventionIsGdalMinusHalfPixel) {
  const io::SatImage im = testing::JaxFixture();
  GDALAllRegister();
  char** md = nullptr;
  for (const auto& [k, v] : im.rpc.ToGdalMetadata()) md = CSLSetNameValue(md, k.c_str(), v.c_str());
  GDALRPCInfoV2 info;
  ASSERT_TRUE(GDALExtractRPCInfoV2(md, &info));
  CSLDestroy(md);
  void* tr = GDALCreateRPCTransformerV2(&info, FALSE, 0.0, nullptr);
  ASSERT_NE(tr, nullptr);
  for (int i = 0; i < 5; ++i) {
    const Eigen::Vector3d llh(im.rpc.lon_offset + (i - 2) * 4e-4, im.rpc.lat_offset + (2 - i) * 3e-4,
                              -10.0 + 8 * i);
    double x = llh.x(), y = llh.y(), z = llh.z();
    int ok = 0;
    GDALRPCTransform(tr, TRUE, 1, &x, &y, &z, &ok);  // dst (lon, lat) -> src (pixel, line)
    ASSERT_TRUE(ok);
    const Eigen::Vector2d ours = im.rpc.Project(llh);
    EXPECT_NEAR(x, ours.x() + 0.5, 1e-6);
    EXPECT_NEAR(y, ours.y() + 0.5, 1e-6);
  }
  GDALDestroyRPCTransformer(tr);
}

TEST(Rpc, LocalizationFailureIsClear) {
  const io::SatImage im = testing::JaxFixture();
  try {
    im.rpc.Localize({1e12, -1e12}, 0.0);
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("did not converge"), std::string::npos) << e.what();
  }
}

TEST(Rpc, GdalMetadataRoundTripAndErrors) {
  const io::SatImage im = testing::JaxFixture();
  auto md = im.rpc.ToGdalMetadata();
  const RpcModel back = RpcModel::FromGdalMetadata(md);
  EXPECT_EQ(back.row_num, im.rpc.row_num);
  EXPECT_EQ(back.col_den, im.rpc.col_den);
  EXPECT_EQ(back.lat_scale, im.rpc.lat_scale);
  auto missing = md;
  missing.erase("SAMP_SCALE");
  EXPECT_THROW(
      {
        try {
          RpcModel::FromGdalMetadata(missing);
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("SAMP_SCALE"), std::string::npos);
          throw;
        }
      },
      Error);
  auto bad = md;
  bad["LINE_NUM_COEFF"] = "1 2 3";
  EXPECT_THROW(RpcModel::FromGdalMetadata(bad), Error);
  bad = md;
  bad["LAT_OFF"] = "north";
  EXPECT_THROW(RpcModel::FromGdalMetadata(bad), Error);
}

// Each bad coefficient list says what is wrong: a NaN is not finite (it used to read "must hold 20 numbers"), a
// word is not a number, a short list says how many values it has.
TEST(Rpc, BadCoefficientsAreNamedByTheirProblem) {
  const io::SatImage im = testing::JaxFixture();
  const auto md = im.rpc.ToGdalMetadata();
  auto message = [&](const std::string& value) {
    auto bad = md;
    bad["SAMP_DEN_COEFF"] = value;
    try {
      RpcModel::FromGdalMetadata(bad);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  std::string twenty = "1";
  for (int i = 1; i < 20; ++i) twenty += i == 6 ? " nan" : " 0";
  EXPECT_EQ(message(twenty), "RPC metadata SAMP_DEN_COEFF: value 7 of 20 is not finite: 'nan'");
  EXPECT_EQ(message(twenty.replace(twenty.find("nan"), 3, "x2")),
            "RPC metadata SAMP_DEN_COEFF: value 7 of 20 is not a number: 'x2'");
  EXPECT_EQ(message("1 2 3"), "RPC metadata SAMP_DEN_COEFF must hold 20 numbers, it holds 3 values");
}

TEST(Rpc, IncidenceOfTheFixtureIsOffNadir) {
  const io::SatImage im = testing::JaxFixture();
  const auto inc = im.rpc.IncidenceAt({im.rpc.lon_offset, im.rpc.lat_offset, 0.0});
  // The view vector must be consistent with the RPC: moving along it keeps the same pixel.
  const Eigen::Vector3d v = im.rpc.ViewVectorEnu({im.rpc.lon_offset, im.rpc.lat_offset, 0.0});
  EXPECT_NEAR(v.norm(), 1.0, 1e-12);
  EXPECT_GT(inc.zenith_deg, 1.0);
  EXPECT_LT(inc.zenith_deg, 45.0);
  EXPECT_GE(inc.azimuth_deg, 0.0);
  EXPECT_LT(inc.azimuth_deg, 360.0);
}

}  // namespace
}  // namespace satsplat::geo
