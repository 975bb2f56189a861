#include "tiling/plan.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "geo/affine.h"
#include "geo/frame.h"
#include "io/dataset.h"
#include "io/raster.h"
#include "synth_scene.h"
#include "test_util.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::tiling {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

// One tiny synthetic scene per test process.
struct Scene {
  fs::path dir, dsm;
  io::Dataset dataset;
};
const Scene& TinyScene() {
  static const Scene scene = [] {
    const testing::SynthScene synthesized = testing::MakeSynthScene("tiling", "tiny", 1);
    Scene s;
    s.dir = synthesized.dir;
    s.dsm = synthesized.init_dsm;
    s.dataset = io::ReadDataset(s.dir);
    return s;
  }();
  return scene;
}

PlanOptions Small() {
  PlanOptions o;
  o.tile_size_m = 24;
  o.overlap_m = 4;
  o.dsm = TinyScene().dsm;
  return o;
}

TEST(Plan, CoresPartitionTheAoiOnTheGridAndExtentsOverlapByTheOverlap) {
  const Plan p = MakePlan(TinyScene().dataset, Small());
  // The tiny scene's DSM is 64 m square: ceil(64 / 24) = 3 tiles a side.
  ASSERT_EQ(p.rows, 3);
  ASSERT_EQ(p.cols, 3);
  ASSERT_EQ(p.tiles.size(), 9u);
  EXPECT_EQ(p.epsg, 32617);
  double area = 0;
  for (const Tile& t : p.tiles) {
    area += t.core.Width() * t.core.Height();
    for (double v : {t.core.e0, t.core.e1, t.extent.e0, t.extent.e1}) {
      EXPECT_NEAR(std::remainder(v - p.aoi.e0, p.grid_step_m), 0.0, 1e-9) << t.id;
    }
    // Cores differ by at most one cell; extents grow by overlap / 2 inside the AOI.
    EXPECT_NEAR(t.core.Width(), 64.0 / 3, p.grid_step_m);
    EXPECT_NEAR(t.extent.e0, std::max(p.aoi.e0, t.core.e0 - 2.0), 1e-9);
    EXPECT_NEAR(t.extent.n1, std::min(p.aoi.n1, t.core.n1 + 2.0), 1e-9);
    EXPECT_DOUBLE_EQ(t.centre_e, 0.5 * (t.core.e0 + t.core.e1));
    EXPECT_TRUE(t.Runnable()) << t.id;
  }
  EXPECT_NEAR(area, p.aoi.Width() * p.aoi.Height(), 1e-6);
  // Neighbours share a band `overlap` wide.
  EXPECT_NEAR(p.Find("r000_c000").extent.e1 - p.Find("r000_c001").extent.e0, 4.0, 1e-9);
  // Rows go south.
  EXPECT_GT(p.Find("r000_c000").centre_n, p.Find("r001_c000").centre_n);
}

TEST(Plan, ImagesPerTileComeWithTheirAffineResidualOverTheTile) {
  const Plan p = MakePlan(TinyScene().dataset, Small());
  const Tile& t = p.Find("r001_c001");
  ASSERT_EQ(t.images.size(), TinyScene().dataset.images.size());
  // The residual is the fit's over the tile box: recompute one.
  const geo::TileFrame frame(geo::UtmZone{17, true},
                             Eigen::Vector3d(std::round(t.centre_e), std::round(t.centre_n), p.h_min));
  const Eigen::Vector3d o = frame.origin();
  const geo::Box3 box{{t.extent.e0 - o.x(), t.extent.n0 - o.y(), 0},
                      {t.extent.e1 - o.x(), t.extent.n1 - o.y(), p.h_max - p.h_min}};
  const auto& im = TinyScene().dataset.images[0];
  const auto fit = geo::FitAffineCamera(im.rpc, frame, box, im.width, im.height);
  EXPECT_EQ(t.images[0].name, im.name);
  EXPECT_DOUBLE_EQ(t.images[0].affine_max_px, fit.max_px);
  EXPECT_LT(fit.max_px, kDefaultMaxAffineResidualPx);
}

TEST(Plan, TilesOutsideTheImagesOrWithLargeResidualsAreFlagged) {
  PlanOptions o = Small();
  // An AOI reaching 400 m east of the scene: the eastern tiles are seen by no image.
  const Plan base = MakePlan(TinyScene().dataset, Small());
  o.aoi = UtmBox{base.aoi.e0, base.aoi.n0, base.aoi.e1 + 400, base.aoi.n1};
  o.dsm.clear();
  o.heights = std::make_pair(base.h_min, base.h_max);
  o.epsg = base.epsg;
  const Plan wide = MakePlan(TinyScene().dataset, o);
  int flagged = 0;
  for (const Tile& t : wide.tiles) {
    if (t.images.empty()) {
      ++flagged;
      ASSERT_FALSE(t.Runnable());
      EXPECT_NE(t.flags[0].find("only 0 image(s)"), std::string::npos) << t.flags[0];
    }
  }
  EXPECT_GT(flagged, 0);
  // A residual limit below what the tiles reach flags every tile.
  PlanOptions strict = Small();
  strict.max_affine_residual_px = 1e-9;
  for (const Tile& t : MakePlan(TinyScene().dataset, strict).tiles) {
    ASSERT_FALSE(t.Runnable());
    EXPECT_NE(t.flags.back().find("affine camera"), std::string::npos);
  }
}

TEST(Plan, WithoutADsmTheAoiIsWhatEnoughImagesSeeAtEveryHeightOnTheGrid) {
  PlanOptions o;
  o.tile_size_m = 24;
  o.overlap_m = 4;
  const Plan p = MakePlan(TinyScene().dataset, o);
  const Plan with_dsm = MakePlan(TinyScene().dataset, Small());
  // The images see the scene and its margin: the area they all see contains most of the DSM's extent.
  EXPECT_LT(p.h_min, p.h_max);
  EXPECT_GT(p.aoi.Width(), 0.8 * with_dsm.aoi.Width());
  EXPECT_GT(p.aoi.Height(), 0.8 * with_dsm.aoi.Height());
  // On the grid: every edge a whole number of cells.
  for (double v : {p.aoi.e0, p.aoi.n0, p.aoi.e1, p.aoi.n1}) {
    EXPECT_NEAR(v / p.grid_step_m, std::round(v / p.grid_step_m), 1e-6) << v;
  }
  // No border ring of tiles that too few images see (the AOI used to come from the footprints' bounding boxes
  // at one height while each tile was tested at both).
  ASSERT_GT(p.tiles.size(), 1u);
  for (const Tile& t : p.tiles) {
    EXPECT_TRUE(t.Runnable()) << t.id << ": " << (t.flags.empty() ? "" : t.flags.front());
  }
}

TEST(Plan, RoundTripsThroughItsFile) {
  const Plan p = MakePlan(TinyScene().dataset, Small());
  const fs::path dir = testing::FreshDir("tiling", "roundtrip_" + std::to_string(::getpid()));
  WritePlan(dir / "plan.json", p);
  const Plan q = ReadPlan(dir / "plan.json");
  ASSERT_EQ(q.tiles.size(), p.tiles.size());
  EXPECT_EQ(q.dataset, p.dataset);
  EXPECT_EQ(q.epsg, p.epsg);
  for (std::size_t i = 0; i < p.tiles.size(); ++i) {
    EXPECT_EQ(q.tiles[i].id, p.tiles[i].id);
    EXPECT_EQ(q.tiles[i].extent.e0, p.tiles[i].extent.e0);
    EXPECT_EQ(q.tiles[i].core.n1, p.tiles[i].core.n1);
    EXPECT_EQ(q.tiles[i].images.size(), p.tiles[i].images.size());
  }
}

TEST(Plan, BadPlanFilesAreRefusedNamingTheFileAndTheProblem) {
  const Plan p = MakePlan(TinyScene().dataset, Small());
  const fs::path dir = testing::FreshDir("tiling", "bad_" + std::to_string(::getpid()));
  WritePlan(dir / "good.json", p);
  const json good = json::parse(ReadTextFile(dir / "good.json"));
  auto write = [&](const std::string& name, const std::string& text) {
    WriteTextAtomically(dir / name, text);
    return testing::FileErrorOf([&] { ReadPlan(dir / name); });
  };
  EXPECT_NE(write("text.json", "not json").find("text.json: is not valid JSON"), std::string::npos);
  EXPECT_NE(write("other.json", R"({"format": "something"})").find("is not a satsplat plan"), std::string::npos);
  json v = good;
  v["version"] = 99;
  EXPECT_NE(write("version.json", v.dump()).find("version 99"), std::string::npos);
  json dup = good;
  dup["tiles"][1]["id"] = dup["tiles"][0]["id"];
  EXPECT_NE(write("dup.json", dup.dump()).find("appears twice"), std::string::npos);
  json out = good;
  out["tiles"][0]["extent"][2] = good["aoi"][2].get<double>() + 50;
  EXPECT_NE(write("outside.json", out.dump()).find("extent in the AOI"), std::string::npos);
  json missing = good;
  missing["tiles"][0].erase("centre");
  EXPECT_NE(write("missing.json", missing.dump()).find("missing or mistyped"), std::string::npos);
  json escape = good;
  escape["tiles"][0]["id"] = "../x";
  EXPECT_NE(write("escape.json", escape.dump()).find("not a plain folder name"), std::string::npos);
}

// A DSM with heights no place on the Earth has (here -1e30, an unflagged fill value) is refused naming it.
TEST(Plan, ADsmWithImplausibleHeightsIsRefusedNamingIt) {
  const fs::path dir = fs::temp_directory_path() / ("satsplat_plan_heights_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  io::RasterFile good(TinyScene().dsm);
  io::Image heights = good.Read({1});
  heights.data[heights.data.size() / 2] = -1e30f;
  io::GeoTiffOptions go;
  go.georeference = good.georeference();
  go.nodata = good.nodata();
  const fs::path bad = dir / "dsm.tif";
  io::WriteGeoTiff(bad, heights, go);
  PlanOptions o = Small();
  o.dsm = bad;
  try {
    MakePlan(TinyScene().dataset, o);
    FAIL() << "no error";
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), bad.string());
    EXPECT_NE(std::string(e.what()).find("outside the plausible range for the Earth"), std::string::npos)
        << e.what();
  }
  fs::remove_all(dir);
}

TEST(PlanOptions, OutOfRangeOptionsAreErrors) {
  PlanOptions o;
  o.overlap_m = o.tile_size_m;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.tile_size_m = 0;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.aoi = UtmBox{10, 0, 0, 10};
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.epsg = 4326;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  EXPECT_NO_THROW(o.Check());
}

}  // namespace
}  // namespace satsplat::tiling
