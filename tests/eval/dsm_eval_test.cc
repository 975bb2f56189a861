#include "eval/dsm_eval.h"

#include <gtest/gtest.h>
#include <ogr_spatialref.h>

#include <cmath>
#include <memory>
#include <numbers>

#include "dsm_files.h"
#include "io/quicklook.h"
#include "io/raster.h"
#include "util/error.h"

namespace satsplat::eval {
namespace {
namespace fs = std::filesystem;
using namespace testing;

// The message of the FileError `fn` throws; fails the test when it throws nothing or something else.
template <typename Fn>
std::string FileErrorOf(Fn&& fn) {
  try {
    fn();
  } catch (const FileError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a FileError: " << e.what();
    return "";
  }
  ADD_FAILURE() << "no error";
  return "";
}

bool Contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

TEST(DsmEval, FilesWithBoxAndClasses) {
  const DsmFixture f = WriteFixture("full");
  const DsmReport r = EvaluateDsmFiles({f.pred, f.gt, f.gt_txt, f.cls}, {});
  const DsmScore& s = r.evaluation.scene;
  EXPECT_LT(s.mae_reg_m, 0.05);
  EXPECT_GT(s.mae_m, 1.0);
  EXPECT_NEAR(s.offset_m[0], 1.5, 0.05);
  EXPECT_NEAR(s.offset_m[1], -1.0, 0.05);
  EXPECT_NEAR(s.offset_m[2], 2.0, 0.02);
  EXPECT_EQ(r.grid.width, kBoxPx);
  EXPECT_FALSE(r.grid.pred_reprojected);
  EXPECT_FALSE(r.grid.pred_resampled);
  // 19 water columns (x + 1.5 > 56 m: columns 109..127) are not evaluated.
  EXPECT_EQ(s.evaluated_pixels, kBoxPx * (kBoxPx - 19));
  ASSERT_TRUE(r.evaluation.buildings);
  EXPECT_LT(r.evaluation.buildings->mae_reg_m, 0.1);
  EXPECT_GT(r.evaluation.buildings->evaluated_pixels, 1000);
  EXPECT_NEAR(r.evaluation.dsmr.offset_m[0], 1.5, 1e-9);
  EXPECT_NEAR(r.evaluation.dsmr.offset_m[1], -1.0, 1e-9);

  const nlohmann::json j = ToJson(r);
  for (const char* key : {"mae_reg_m", "mae_m", "offset_m", "rmse_m", "median_ae_m", "completeness", "buildings",
                          "dsmr", "grid", "settings", "evaluated_pixels", "scored_pixels"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_EQ(j["offset_m"].size(), 3u);
  EXPECT_TRUE(j["buildings"].contains("mae_reg_m"));
  EXPECT_TRUE(j["dsmr"].contains("mae_m"));
  EXPECT_EQ(j["dsmr"]["offset_m"].size(), 3u);
  EXPECT_EQ(j["settings"]["error_clip_m"], kDefaultErrorClipM);
  EXPECT_TRUE(Contains(ToText(r), "MAE_reg"));

  // Without the class raster the water strip counts: 8 m off on 19 of 128 columns.
  const DsmReport no_cls = EvaluateDsmFiles({f.pred, f.gt, f.gt_txt, std::nullopt}, {});
  EXPECT_NEAR(no_cls.evaluation.scene.mae_reg_m, 8.0 * 19 / 128, 0.02);
  EXPECT_FALSE(no_cls.evaluation.buildings);
  EXPECT_EQ(no_cls.evaluation.scene.evaluated_pixels, kBoxPx * kBoxPx);
}

TEST(DsmEval, GroundTruthIsCroppedToTheBox) {
  const DsmFixture f = WriteFixture("crop");
  // A ground truth 16 px larger on every side; the DSM.txt box is the fixture's.
  const fs::path big = f.dir / "big_DSM.tif";
  WriteGrid(big, kBoxPx + 32, kBoxPx + 32, kBoxEasting - 8, kBoxNorthingTop + 8, kBoxGsd, ShiftedScene);
  const DsmReport r = EvaluateDsmFiles({f.pred, big, f.gt_txt, std::nullopt}, {});
  EXPECT_EQ(r.grid.width, kBoxPx);
  EXPECT_EQ(r.grid.height, kBoxPx);
  EXPECT_DOUBLE_EQ(r.grid.box.geotransform[0], kBoxEasting);
  EXPECT_DOUBLE_EQ(r.grid.box.geotransform[3], kBoxNorthingTop);
  const DsmReport whole = EvaluateDsmFiles({f.pred, f.gt, std::nullopt, std::nullopt}, {});
  EXPECT_NEAR(r.evaluation.scene.mae_reg_m, whole.evaluation.scene.mae_reg_m, 1e-9);
}

TEST(DsmEval, BoxErrorsNameTheBoxFile) {
  const DsmFixture f = WriteFixture("box");
  const fs::path shifted = f.dir / "shifted.txt";
  WriteDsmTxt(shifted, kBoxEasting + 0.2, kBoxNorthingTop - 64, kBoxPx, kBoxGsd);
  std::string msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, f.gt, shifted, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, shifted.string()) && Contains(msg, "pixel corner")) << msg;
  const fs::path outside = f.dir / "outside.txt";
  WriteDsmTxt(outside, kBoxEasting + 10, kBoxNorthingTop - 64, kBoxPx, kBoxGsd);
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, f.gt, outside, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, outside.string()) && Contains(msg, "not inside")) << msg;
  const fs::path coarse = f.dir / "coarse.txt";
  WriteDsmTxt(coarse, kBoxEasting, kBoxNorthingTop - 64, 64, 1.0);
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, f.gt, coarse, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, coarse.string()) && Contains(msg, "GSD")) << msg;
  const fs::path junk = f.dir / "junk.txt";
  std::ofstream(junk) << "not numbers\n";
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, f.gt, junk, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, junk.string())) << msg;
}

TEST(DsmEval, PredictionInAnotherCrsIsReprojected) {
  const DsmFixture f = WriteFixture("crs");
  OGRSpatialReference utm, geo;
  utm.importFromEPSG(kUtm17N);
  geo.importFromEPSG(4326);
  utm.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  geo.SetAxisMappingStrategy(OAMS_TRADITIONAL_GIS_ORDER);
  std::unique_ptr<OGRCoordinateTransformation> to_utm(OGRCreateCoordinateTransformation(&geo, &utm));
  std::unique_ptr<OGRCoordinateTransformation> to_geo(OGRCreateCoordinateTransformation(&utm, &geo));
  ASSERT_TRUE(to_utm && to_geo);
  // A lon/lat grid of about 0.25 m pixels covering the box with 8 m to spare.
  double lon0 = kBoxEasting - 8, lat0 = kBoxNorthingTop + 8, lon1 = kBoxEasting + 72, lat1 = kBoxNorthingTop - 72;
  ASSERT_TRUE(to_geo->Transform(1, &lon0, &lat0));
  ASSERT_TRUE(to_geo->Transform(1, &lon1, &lat1));
  const double dlat = 0.25 / 111000.0, dlon = 0.25 / (111000.0 * std::cos(lat0 * std::numbers::pi / 180));
  const int w = int((lon1 - lon0) / dlon), h = int((lat0 - lat1) / dlat);
  io::Image img(w, h, 1);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      double x = lon0 + (c + 0.5) * dlon, y = lat0 - (r + 0.5) * dlat;
      to_utm->Transform(1, &x, &y);
      img.at(0, r, c) = float(SceneHeight(x - kBoxEasting, y - kBoxNorthingTop));
    }
  io::GeoTiffOptions o;
  o.georeference = io::GeoReference{{lon0, dlon, 0, lat0, 0, -dlat}, 4326, ""};
  const fs::path pred = f.dir / "pred_lonlat.tif";
  io::WriteGeoTiff(pred, img, o);
  const DsmReport r = EvaluateDsmFiles({pred, f.gt, f.gt_txt, f.cls}, {});
  EXPECT_TRUE(r.grid.pred_reprojected);
  EXPECT_LT(r.evaluation.scene.mae_reg_m, 0.1);
  EXPECT_NEAR(r.evaluation.scene.offset_m[0], 1.5, 0.1);
  EXPECT_NEAR(r.evaluation.scene.offset_m[1], -1.0, 0.1);
  EXPECT_NEAR(r.evaluation.scene.offset_m[2], 2.0, 0.05);
}

TEST(DsmEval, FinerPredictionIsResampled) {
  const DsmFixture f = WriteFixture("finer");
  const fs::path pred = f.dir / "fine.tif";
  WriteGrid(pred, 2 * (kBoxPx + 40), 2 * (kBoxPx + 40), kBoxEasting - 10, kBoxNorthingTop + 10, kBoxGsd / 2,
            SceneHeight);
  const DsmReport r = EvaluateDsmFiles({pred, f.gt, f.gt_txt, std::nullopt}, {});
  EXPECT_TRUE(r.grid.pred_resampled);
  EXPECT_FALSE(r.grid.pred_reprojected);
  EXPECT_LT(r.evaluation.scene.mae_reg_m, 0.05);
}

TEST(DsmEval, BadPredictionsNameThePrediction) {
  const DsmFixture f = WriteFixture("badpred");
  const fs::path no_geo = f.dir / "no_geo.tif";
  WriteGrid(no_geo, 64, 64, 0, 0, 1, SceneHeight, std::nullopt);
  std::string msg = FileErrorOf([&] { EvaluateDsmFiles({no_geo, f.gt, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, no_geo.string()) && Contains(msg, "georeference")) << msg;

  const fs::path far = f.dir / "far.tif";
  WriteGrid(far, 64, 64, kBoxEasting + 10000, kBoxNorthingTop, kBoxGsd, SceneHeight);
  msg = FileErrorOf([&] { EvaluateDsmFiles({far, f.gt, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, far.string()) && Contains(msg, "does not overlap")) << msg;

  const fs::path empty = f.dir / "nodata.tif";
  WriteGrid(
      empty, 64, 64, kBoxEasting, kBoxNorthingTop, kBoxGsd, [](double, double) { return -9999.0; }, kUtm17N,
      -9999.0);
  msg = FileErrorOf([&] { EvaluateDsmFiles({empty, f.gt, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, empty.string()) && Contains(msg, "only nodata")) << msg;

  // Valid pixels, but only outside the box: nodata over it.
  const fs::path beside = f.dir / "beside.tif";
  WriteGrid(
      beside, kBoxPx + 40, kBoxPx, kBoxEasting, kBoxNorthingTop, kBoxGsd,
      [](double x, double) { return x < 64 ? -9999.0 : 1.0; }, kUtm17N, -9999.0);
  msg = FileErrorOf([&] { EvaluateDsmFiles({beside, f.gt, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, beside.string()) && Contains(msg, "only nodata")) << msg;

  msg = FileErrorOf([&] { EvaluateDsmFiles({f.dir / "missing.tif", f.gt, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, "missing.tif")) << msg;
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, f.dir / "missing_gt.tif", f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, "missing_gt.tif")) << msg;

  // Heights no place on the Earth has (geo/wgs84.h): a unit or an unflagged fill value, not a score.
  const fs::path huge = f.dir / "huge.tif";
  WriteGrid(huge, kBoxPx + 40, kBoxPx + 40, kBoxEasting - 10, kBoxNorthingTop + 10, kBoxGsd,
            [](double, double) { return 1e30; });
  msg = FileErrorOf([&] { EvaluateDsmFiles({huge, f.gt, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, huge.string()) && Contains(msg, "outside the plausible range for the Earth")) << msg;

  const fs::path degenerate = f.dir / "degenerate.tif";
  {
    io::Image img(16, 16, 1, 5.0f);
    io::GeoTiffOptions o;
    o.georeference = io::GeoReference{{kBoxEasting, 0.5, 0.5, kBoxNorthingTop, 0.5, 0.5}, kUtm17N, ""};
    io::WriteGeoTiff(degenerate, img, o);
  }
  msg = FileErrorOf([&] { EvaluateDsmFiles({degenerate, f.gt, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, degenerate.string()) && Contains(msg, "degenerate")) << msg;
}

TEST(DsmEval, BadGroundTruthAndClassesNameTheirFile) {
  const DsmFixture f = WriteFixture("badgt");
  const fs::path empty = f.dir / "gt_nodata.tif";
  WriteGrid(
      empty, kBoxPx, kBoxPx, kBoxEasting, kBoxNorthingTop, kBoxGsd, [](double, double) { return -9999.0; },
      kUtm17N, -9999.0);
  std::string msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, empty, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, empty.string()) && Contains(msg, "all nodata")) << msg;

  const fs::path no_geo = f.dir / "gt_no_geo.tif";
  WriteGrid(no_geo, 64, 64, kBoxEasting, kBoxNorthingTop, kBoxGsd, ShiftedScene, std::nullopt);
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, no_geo, std::nullopt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, no_geo.string()) && Contains(msg, "--gt-txt")) << msg;
  // With a box of another size it is not.
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, no_geo, f.gt_txt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, no_geo.string()) && Contains(msg, "differs from the 128 px box")) << msg;
  // With the box, a georeference-less ground truth of the box's size is usable.
  WriteGrid(no_geo, kBoxPx, kBoxPx, kBoxEasting, kBoxNorthingTop, kBoxGsd, ShiftedScene, std::nullopt);
  EXPECT_LT(EvaluateDsmFiles({f.pred, no_geo, f.gt_txt, f.cls}, {}).evaluation.scene.mae_reg_m, 0.05);

  const fs::path rotated = f.dir / "gt_rotated.tif";
  {
    io::Image img(32, 32, 1, 5.0f);
    io::GeoTiffOptions o;
    o.georeference = io::GeoReference{{kBoxEasting, 0.5, 0.1, kBoxNorthingTop, 0.1, -0.5}, kUtm17N, ""};
    io::WriteGeoTiff(rotated, img, o);
  }
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, rotated, std::nullopt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, rotated.string()) && Contains(msg, "north-up")) << msg;

  const fs::path lonlat = f.dir / "gt_lonlat.tif";
  WriteGrid(
      lonlat, 32, 32, -81.6, 30.3, 5e-6, [](double, double) { return 5.0; }, 4326);
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, lonlat, std::nullopt, std::nullopt}, {}); });
  EXPECT_TRUE(Contains(msg, lonlat.string()) && Contains(msg, "projected CRS in metres")) << msg;

  const fs::path all_water = f.dir / "water_CLS.tif";
  WriteGrid(all_water, kBoxPx, kBoxPx, kBoxEasting, kBoxNorthingTop, kBoxGsd, [](double, double) { return 9.0; });
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, f.gt, f.gt_txt, all_water}, {}); });
  EXPECT_TRUE(Contains(msg, all_water.string()) && Contains(msg, "water")) << msg;

  const fs::path odd = f.dir / "odd_CLS.tif";
  WriteGrid(
      odd, 10, 10, 0, 0, 1, [](double, double) { return 2.0; }, std::nullopt);
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, f.gt, f.gt_txt, odd}, {}); });
  EXPECT_TRUE(Contains(msg, odd.string()) && Contains(msg, "size")) << msg;

  const fs::path cls_far = f.dir / "far_CLS.tif";
  WriteGrid(cls_far, 16, 16, kBoxEasting + 5000, kBoxNorthingTop, kBoxGsd, [](double, double) { return 2.0; });
  msg = FileErrorOf([&] { EvaluateDsmFiles({f.pred, f.gt, f.gt_txt, cls_far}, {}); });
  EXPECT_TRUE(Contains(msg, cls_far.string()) && Contains(msg, "does not overlap")) << msg;
}

TEST(DsmEval, QuicklooksAreWrittenAtomically) {
  const DsmFixture f = WriteFixture("png");
  const DsmReport r = EvaluateDsmFiles({f.pred, f.gt, f.gt_txt, f.cls}, {});
  const fs::path out = f.dir / "quicklooks";
  const DsmQuicklookPaths p = WriteDsmQuicklooks(r, out, "pred_dsm");
  EXPECT_EQ(p.error_png, out / "pred_dsm_error.png");
  EXPECT_EQ(p.dsm_png, out / "pred_dsm_dsm.png");
  EXPECT_EQ(std::distance(fs::directory_iterator(out), fs::directory_iterator()), 2) << "temporary left behind";
  // The map with its legend (io::LegendLayout) at the box's size.
  const io::MapLayout l = io::LegendLayout(kBoxPx, kBoxPx, kBoxGsd);
  for (const fs::path& png : {p.error_png, p.dsm_png}) {
    const io::RasterFile file(png);
    EXPECT_EQ(file.width(), l.width);
    EXPECT_EQ(file.height(), l.height);
    EXPECT_EQ(file.bands(), 3);
  }
  // Water is not scored: the error map shows no data there (black), a scored pixel is near white.
  const io::Image err = io::RasterFile(p.error_png).Read();
  EXPECT_EQ(err.at(0, l.map_y + 64, l.map_x + kBoxPx - 1), 0.0f);
  EXPECT_GT(err.at(1, l.map_y + 64, l.map_x + 40), 240.0f);
}

}  // namespace
}  // namespace satsplat::eval
