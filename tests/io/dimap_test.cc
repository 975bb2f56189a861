#include "io/dimap.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <regex>

#include "io/dataset.h"
#include "io/raster.h"
#include "io/satnerf_json.h"
#include "test_util.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace {
namespace fs = std::filesystem;

const fs::path kFixture = fs::path(SATSPLAT_TEST_DATA_DIR) / "JAX_068_001_RGB.json";

// The real WorldView-3 camera of the fixture, and a picture whose every pixel differs from its neighbours.
const geo::RpcModel& FixtureRpc() {
  static const geo::RpcModel rpc = ReadSatNerfJson(kFixture).rpc;
  return rpc;
}
Image Picture(int w, int h, int bands, int max_value) {
  Image img(w, h, bands);
  for (int b = 0; b < bands; ++b)
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) img.at(b, r, c) = float((r * 131 + c * 17 + b * 1009) % (max_value + 1));
  return img;
}

DimapWriteOptions PanOptions(const std::string& product) {
  DimapWriteOptions o;
  o.product = product;
  o.tile_size = 128;
  o.acquisition_time = ParseUtcTime("2016-03-14T15:59:26.5Z");
  o.sun_azimuth_deg = 141.25;
  o.sun_elevation_deg = 52.5;
  return o;
}

// Expects ReadDataset(dir) to throw a FileError naming `file` whose message contains `needle`.
void ExpectDatasetError(const fs::path& dir, const fs::path& file, const std::string& needle) {
  try {
    ReadDataset(dir);
    ADD_FAILURE() << "no error for " << dir;
  } catch (const FileError& e) {
    EXPECT_EQ(fs::path(e.path()).lexically_normal(), file.lexically_normal()) << e.what();
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << "not one line: " << e.what();
  }
}

// A 12-bit panchromatic product of 3 x 3 tiles (the last row and column partial), in a delivery's product folder:
// read from the delivery's top folder, it is one image of the tiles' full size, with the RPC, time and sun it was
// written with, and every window (across tile edges too) holds the pixels written.
TEST(Dimap, APanchromaticProductInItsDeliveryFolderReadsAsOneImage) {
  const fs::path root = testing::FreshDir("dimap", "pan");
  const Image pic = Picture(300, 260, 1, 4095);
  const fs::path dim = WriteDimapProduct(root / "PROD_SO19000001" / "IMG_PHR1A_P_001", pic, FixtureRpc(),
                                         PanOptions("PHR1A_P_201603141559265_SEN_1234567101-001"));
  EXPECT_TRUE(fs::exists(root / "PROD_SO19000001" / "IMG_PHR1A_P_001" /
                         "IMG_PHR1A_P_201603141559265_SEN_1234567101-001_R3C3.JP2"));
  const Dataset ds = ReadDataset(root);
  EXPECT_EQ(ds.layout, DatasetLayout::kDimap);
  EXPECT_STREQ(LayoutName(ds.layout), "dimap");
  ASSERT_EQ(ds.images.size(), 1u);
  const SatImage& im = ds.images[0];
  EXPECT_EQ(im.name, "PHR1A_P_201603141559265_SEN_1234567101-001");
  EXPECT_EQ(im.image_path, dim);
  EXPECT_EQ(im.width, 300);
  EXPECT_EQ(im.height, 260);
  EXPECT_EQ(im.bands, 1);
  EXPECT_EQ(im.bits_per_sample, 12);
  ASSERT_TRUE(im.acquisition_time && im.sun_azimuth_deg && im.sun_elevation_deg);
  EXPECT_EQ(im.acquisition_time->Iso8601(), "2016-03-14T15:59:26.500000Z");
  EXPECT_DOUBLE_EQ(*im.sun_azimuth_deg, 141.25);
  EXPECT_DOUBLE_EQ(*im.sun_elevation_deg, 52.5);
  // Pleiades' RPC documents count pixel centres from 1; the camera read back is the 0-based one written.
  for (const double h : {-20.0, 5.0, 40.0}) {
    for (const Eigen::Vector2d& px :
         {Eigen::Vector2d(10, 20), Eigen::Vector2d(150, 130), Eigen::Vector2d(290, 250)}) {
      const Eigen::Vector2d ll = FixtureRpc().Localize(px, h);
      const Eigen::Vector3d llh(ll.x(), ll.y(), h);
      EXPECT_LT((im.rpc.Project(llh) - FixtureRpc().Project(llh)).norm(), 1e-6) << px.transpose() << " h " << h;
    }
  }
  const RasterFile f(im.image_path);
  EXPECT_EQ(f.VisibleBands(), std::vector<int>{1});
  const Image win = f.ReadWindow(100, 90, 120, 100);  // spans four tiles
  for (int r = 0; r < win.height; ++r)
    for (int c = 0; c < win.width; ++c) ASSERT_EQ(win.at(0, r, c), pic.at(0, 90 + r, 100 + c)) << r << "," << c;
  EXPECT_EQ(f.Read().data, pic.data);
}

// A 4-band multispectral product (B0 blue, B1 green, B2 red, B3 NIR in file order): the visible picture is the
// bands its document displays as red, green and blue; a 4-band product without a display order is an error that
// names the document.
TEST(Dimap, AMultispectralProductShowsTheBandsItsDocumentDisplays) {
  const fs::path root = testing::FreshDir("dimap", "ms");
  DimapWriteOptions o = PanOptions("PHR1B_MS_201603141559265_SEN_1234567201-001");
  o.display_rgb = std::array<std::string, 3>{"B2", "B1", "B0"};
  const Image pic = Picture(140, 130, 4, 4095);
  const fs::path dim = WriteDimapProduct(root / "IMG_PHR1B_MS_002", pic, FixtureRpc(), o);
  const DimapDocument d = ReadDimapDocument(dim);
  EXPECT_EQ(d.band_ids, (std::vector<std::string>{"B0", "B1", "B2", "B3"}));
  EXPECT_EQ(d.spectral_processing, "MS");
  EXPECT_EQ(d.data_files.size(), 4u);
  EXPECT_EQ(d.rpc_file.filename(), "RPC_PHR1B_MS_201603141559265_SEN_1234567201-001.XML");
  const Dataset ds = ReadDataset(root);
  ASSERT_EQ(ds.images.size(), 1u);
  const RasterFile f(ds.images[0].image_path);
  EXPECT_EQ(f.VisibleBands(), (std::vector<int>{3, 2, 1}));
  const Image vis = ReadVisibleWindow(f, 0, 0, 140, 130);
  const Image raw = f.Read();
  const double white = vis.at(0, 5, 7) > 0 ? raw.at(2, 5, 7) / vis.at(0, 5, 7) : 0;
  EXPECT_GT(white, 0);
  EXPECT_NEAR(vis.at(2, 5, 7) * white, raw.at(0, 5, 7), 1e-2 * white) << "blue is band 1 (B0)";

  const fs::path plain = testing::FreshDir("dimap", "ms_without_display");
  o.display_rgb.reset();
  const fs::path dim2 = WriteDimapProduct(plain, pic, FixtureRpc(), o);
  ExpectDatasetError(plain, dim2, "no red, green and blue");
}

// Several products below one folder are the dataset's images, in name order; products deeper than the search
// reaches are not looked for; a folder of plain JPEG 2000 files with RPC sidecars is the generic layout.
TEST(Dimap, EveryProductOfADeliveryIsAnImage) {
  const fs::path root = testing::FreshDir("dimap", "tristereo");
  const Image pic = Picture(96, 80, 1, 4095);
  for (const char* n : {"003", "001", "002"}) {
    WriteDimapProduct(root / "PROD" / (std::string("IMG_PHR1A_P_") + n), pic, FixtureRpc(),
                      PanOptions(std::string("PHR1A_P_2016031415592") + n + "_SEN_1-001"));
  }
  WriteDimapProduct(root / "a" / "b" / "c", pic, FixtureRpc(), PanOptions("TOO_DEEP"));
  const Dataset ds = ReadDataset(root);
  ASSERT_EQ(ds.images.size(), 3u);
  EXPECT_EQ(ds.images[0].name, "PHR1A_P_2016031415592001_SEN_1-001");
  EXPECT_EQ(ds.images[2].name, "PHR1A_P_2016031415592003_SEN_1-001");
}

TEST(DimapBadInput, IncompleteOrWrongDeliveriesNameTheDocument) {
  const Image pic = Picture(200, 150, 1, 4095);
  {
    const fs::path root = testing::FreshDir("dimap", "missing_tile");
    const fs::path dim = WriteDimapProduct(root, pic, FixtureRpc(), PanOptions("P_MISSING"));
    fs::remove(root / "IMG_P_MISSING_R2C1.JP2");
    ExpectDatasetError(root, dim, "IMG_P_MISSING_R2C1.JP2 which does not exist");
  }
  {
    // A tile cut short (an interrupted download) fails when the dataset is read, naming the tile and its
    // document, though the mosaic's own first and last blocks lie in other tiles.
    const fs::path root = testing::FreshDir("dimap", "truncated_tile");
    const fs::path dim = WriteDimapProduct(root, pic, FixtureRpc(), PanOptions("P_CUT"));
    const fs::path tile = root / "IMG_P_CUT_R1C2.JP2";
    ASSERT_TRUE(fs::exists(tile));
    fs::resize_file(tile, fs::file_size(tile) / 2);
    ExpectDatasetError(root, dim, "its tile IMG_P_CUT_R1C2.JP2 cannot be read");
  }
  {
    const fs::path root = testing::FreshDir("dimap", "missing_rpc");
    const fs::path dim = WriteDimapProduct(root, pic, FixtureRpc(), PanOptions("P_NORPC"));
    fs::remove(root / "RPC_P_NORPC.XML");
    ExpectDatasetError(root, dim, "RPC model");
  }
  {
    const fs::path root = testing::FreshDir("dimap", "no_rpc_named");
    const fs::path dim = WriteDimapProduct(root, pic, FixtureRpc(), PanOptions("P_UNNAMED"));
    std::string text = ReadTextFile(dim);
    text = std::regex_replace(text, std::regex("<Geoposition>.*</Geoposition>"), "");
    WriteTextAtomically(dim, text);
    ExpectDatasetError(root, dim, "names no RPC model");
  }
  {
    const fs::path root = testing::FreshDir("dimap", "bad_rpc");
    const fs::path dim = WriteDimapProduct(root, pic, FixtureRpc(), PanOptions("P_BADRPC"));
    WriteTextAtomically(root / "RPC_P_BADRPC.XML", "<Dimap_Document><Nothing/></Dimap_Document>\n");
    ExpectDatasetError(root, dim, "RPC");
  }
  {
    const fs::path root = testing::FreshDir("dimap", "not_xml");
    WriteTextAtomically(root / "DIM_BROKEN.XML", "<Dimap_Document><Raster_Data>");
    ExpectDatasetError(root, root / "DIM_BROKEN.XML", "is not XML");
  }
  {
    const fs::path root = testing::FreshDir("dimap", "volume");
    WriteTextAtomically(root / "DIM_VOLUME.XML",
                        "<Dimap_Document><Dataset_Content></Dataset_Content></Dimap_Document>\n");
    ExpectDatasetError(root, root / "DIM_VOLUME.XML", "not a product document");
  }
  {
    const fs::path root = testing::FreshDir("dimap", "no_size");
    const fs::path dim = WriteDimapProduct(root, pic, FixtureRpc(), PanOptions("P_NOSIZE"));
    WriteTextAtomically(dim, std::regex_replace(ReadTextFile(dim), std::regex("<NCOLS>200</NCOLS>"), ""));
    ExpectDatasetError(root, dim, "NCOLS");
  }
  {
    const fs::path root = testing::FreshDir("dimap", "bad_sun");
    const fs::path dim = WriteDimapProduct(root, pic, FixtureRpc(), PanOptions("P_BADSUN"));
    WriteTextAtomically(dim, std::regex_replace(ReadTextFile(dim), std::regex("52.500000"), "high"));
    ExpectDatasetError(root, dim, "SUN_ELEVATION is not a number");
  }
  {
    const fs::path root = testing::FreshDir("dimap", "twice");
    WriteDimapProduct(root / "a", pic, FixtureRpc(), PanOptions("P_SAME"));
    const fs::path second = WriteDimapProduct(root / "b", pic, FixtureRpc(), PanOptions("P_SAME"));
    ExpectDatasetError(root, second, "second product named P_SAME");
  }
}

}  // namespace
}  // namespace satsplat::io
