#include "io/raster.h"

#include <gdal_priv.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "io/satnerf_json.h"
#include "test_util.h"
#include "util/error.h"

namespace satsplat::io {
namespace {
namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) { return testing::FreshDir("raster", name); }

TEST(Raster, GeoTiffRoundTripWithCrsNodataAndRpc) {
  const fs::path d = FreshDir("roundtrip");
  Image img(37, 21, 1);
  for (int r = 0; r < img.height; ++r)
    for (int c = 0; c < img.width; ++c) img.at(0, r, c) = 0.25f * float(r * img.width + c);
  img.at(0, 3, 4) = -9999.0f;
  GeoTiffOptions o;
  o.nodata = -9999.0;
  o.georeference = GeoReference{{435000.0, 0.5, 0, 3358000.0, 0, -0.5}, 32617, ""};
  o.rpc = ReadSatNerfJson(std::string(SATSPLAT_TEST_DATA_DIR) + "/JAX_068_001_RGB.json").rpc;
  o.metadata["SUN_AZIMUTH"] = "150.3";
  WriteGeoTiff(d / "dsm.tif", img, o);
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1) << "temporary left behind";

  RasterFile f(d / "dsm.tif");
  EXPECT_EQ(f.width(), 37);
  EXPECT_EQ(f.height(), 21);
  EXPECT_EQ(f.sample_type(), SampleType::kFloat32);
  ASSERT_TRUE(f.nodata());
  EXPECT_EQ(*f.nodata(), -9999.0);
  const auto g = f.georeference();
  ASSERT_TRUE(g);
  EXPECT_EQ(g->epsg, 32617);
  EXPECT_DOUBLE_EQ(g->geotransform[0], 435000.0);
  EXPECT_DOUBLE_EQ(g->geotransform[5], -0.5);
  EXPECT_EQ(f.Metadata().at("SUN_AZIMUTH"), "150.3");
  ASSERT_TRUE(f.HasRpc());
  EXPECT_EQ(f.ReadRpc().col_num, o.rpc->col_num);
  const Image back = f.Read();
  EXPECT_EQ(back.data, img.data);
}

TEST(Raster, IntegerTypesAreRoundedAndClamped) {
  const fs::path d = FreshDir("types");
  Image img(4, 1, 3);
  const float vals[] = {-3.f, 12.4f, 12.6f, 300.f};
  for (int b = 0; b < 3; ++b)
    for (int c = 0; c < 4; ++c) img.at(b, 0, c) = vals[c];
  GeoTiffOptions o;
  o.type = SampleType::kByte;
  WriteGeoTiff(d / "rgb.tif", img, o);
  RasterFile f(d / "rgb.tif");
  EXPECT_EQ(f.bands(), 3);
  EXPECT_EQ(f.bits_per_sample(), 8);
  const Image back = f.Read();
  EXPECT_EQ(back.at(2, 0, 0), 0.f);
  EXPECT_EQ(back.at(2, 0, 1), 12.f);
  EXPECT_EQ(back.at(2, 0, 2), 13.f);
  EXPECT_EQ(back.at(2, 0, 3), 255.f);
  EXPECT_FALSE(f.HasRpc());
  EXPECT_THROW(f.ReadRpc(), FileError);
}

TEST(Raster, OpenErrorsNameTheFile) {
  const fs::path d = FreshDir("errors");
  EXPECT_THROW(RasterFile(d / "missing.tif"), FileError);
  { std::ofstream(d / "junk.tif") << "this is not a tiff"; }
  try {
    RasterFile f(d / "junk.tif");
    FAIL();
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), (d / "junk.tif").string());
  }
}

}  // namespace
}  // namespace satsplat::io

namespace satsplat::io {
namespace {

// A `bands`-band GeoTIFF whose bands carry the given GDAL colour interpretations (GCI_Undefined: none).
std::filesystem::path BandsFile(const std::string& name, const std::vector<GDALColorInterp>& interps) {
  const std::filesystem::path p = testing::FreshDir("raster", "bands") / (name + ".tif");
  Image img(8, 6, int(interps.size()), 7.0f);
  GeoTiffOptions o;
  o.type = SampleType::kByte;
  WriteGeoTiff(p, img, o);
  GDALDataset* ds = GDALDataset::Open(p.c_str(), GDAL_OF_RASTER | GDAL_OF_UPDATE);
  for (std::size_t b = 0; b < interps.size(); ++b)
    ds->GetRasterBand(int(b) + 1)->SetColorInterpretation(interps[b]);
  GDALClose(ds);
  return p;
}

std::string VisibleBandsError(const std::filesystem::path& p) {
  try {
    RasterFile(p).VisibleBands();
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), p.string());
    return e.what();
  }
  return "";
}

// Which bands make the picture: by colour interpretation where the file says, never a silent guess where it is
// ambiguous (2 bands used to become b1, b2, b2 and a 4-band B, G, R, NIR product blue, green, red as RGB).
TEST(Raster, VisibleBandsFollowTheColourInterpretationAndRefuseAmbiguousLayouts) {
  const auto u = GCI_Undefined;
  EXPECT_EQ(RasterFile(BandsFile("pan", {GCI_GrayIndex})).VisibleBands(), (std::vector<int>{1}));
  EXPECT_EQ(RasterFile(BandsFile("pan_alpha", {GCI_GrayIndex, GCI_AlphaBand})).VisibleBands(),
            (std::vector<int>{1}));
  EXPECT_EQ(RasterFile(BandsFile("rgb", {u, u, u})).VisibleBands(), (std::vector<int>{1, 2, 3}));
  EXPECT_EQ(RasterFile(BandsFile("bgr", {GCI_BlueBand, GCI_GreenBand, GCI_RedBand})).VisibleBands(),
            (std::vector<int>{3, 2, 1}));
  EXPECT_EQ(RasterFile(BandsFile("bgrn", {GCI_BlueBand, GCI_GreenBand, GCI_RedBand, u})).VisibleBands(),
            (std::vector<int>{3, 2, 1}));
  EXPECT_EQ(RasterFile(BandsFile("rgba", {u, u, u, GCI_AlphaBand})).VisibleBands(), (std::vector<int>{1, 2, 3}));
  EXPECT_NE(VisibleBandsError(BandsFile("two", {u, u})).find("has 2 bands without an alpha band"),
            std::string::npos);
  EXPECT_NE(VisibleBandsError(BandsFile("four", {u, u, u, u})).find("has 4 bands and no red, green and blue"),
            std::string::npos);
}

}  // namespace
}  // namespace satsplat::io
