// satsplat render: ortho and orbit views of a model, a training image, the truth of a synthetic scene, and bad
// inputs (one clear error, exit 1, nothing written).

#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "cli_helpers.h"
#include "io/model_store.h"
#include "io/raster.h"
#include "render_scene.h"
#include "synth_scene.h"
#include "test_util.h"
#include "util/atomic_file.h"

namespace satsplat {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

const Eigen::Vector3d kOrigin(436568, 3357754, -25);

// A model of the textured plane with a block, and a views.json with one training view "img".
fs::path WriteModel(const fs::path& dir) {
  io::StoredModel m;
  m.utm_epsg = 32617;
  m.origin_utm_h = kOrigin;
  m.surfels = testing::TexturedPlane(8.0, true);
  m.image_names = {"img"};
  m.radiometry = {splat::Radiometry{}};
  m.camera_offsets_px = {Eigen::Vector2d(0.2, 0.1)};
  io::WriteModelHdf5(dir / "model.h5", m);
  const json views = {{"format", "satsplat-views"},
                      {"version", 1},
                      {"utm_epsg", 32617},
                      {"origin_utm_h", {kOrigin.x(), kOrigin.y(), kOrigin.z()}},
                      {"box_in_tile", {-8, -8, -1, 8, 8, 5}},
                      {"source_gsd_m", 0.5},
                      {"views",
                       {{{"name", "img"},
                         {"width", 30},
                         {"height", 28},
                         {"W", {{1.9, 0.3, 0.2}, {0.3, -1.9, -0.6}}},
                         {"b", {15, 14}},
                         {"sun_dir_in_tile", {0.5, 0.3, 0.81}},
                         {"depth_map", false}}}}};
  WriteTextAtomically(dir / "views.json", views.dump());
  return dir / "model.h5";
}

TEST(RenderCli, OrthoViewWritesPngAndAltitude) {
  const fs::path dir = testing::FreshDir("render_cli", "ortho");
  const fs::path model = WriteModel(dir);
  const auto r =
      testing::RunSatsplat(fmt::format("render {} --out {} --view 0,90,1 --sun 135,50 --target "
                                       "436568,3357754,-25 --size 32,32 --tile-px 16 --backend cpu",
                                       model.string(), (dir / "ortho").string()));
  ASSERT_EQ(r.status, 0) << r.err;
  ASSERT_TRUE(fs::exists(dir / "ortho" / "view_000.png"));
  const io::RasterFile alt(dir / "ortho" / "altitude" / "view_000.tif");
  const auto gr = alt.georeference();
  ASSERT_TRUE(gr.has_value());
  EXPECT_EQ(gr->epsg, 32617);
  EXPECT_NEAR(gr->geotransform[0], kOrigin.x() - 8, 1e-6);
  EXPECT_NEAR(gr->geotransform[3], kOrigin.y() + 8, 1e-6);
  EXPECT_NEAR(gr->geotransform[1], 0.5, 1e-9);
  EXPECT_NEAR(gr->geotransform[5], -0.5, 1e-9);
  const io::Image a = alt.Read();
  EXPECT_NEAR(a.at(0, 24, 8), -25.0, 1e-3);  // (-3.75, -4.25): the plane
  EXPECT_NEAR(a.at(0, 11, 21), -21.0, 0.1);  // (2.75, 2.25): the block's roof (the plane shows through 2 %)
  const json report = json::parse(ReadTextFile(dir / "ortho" / "render.json"));
  EXPECT_EQ(report.at("views").size(), 1u);
  EXPECT_DOUBLE_EQ(report.at("sun").at("elevation_deg").get<double>(), 50.0);
}

TEST(RenderCli, OrbitZoomImageAndTruth) {
  const fs::path dir = testing::FreshDir("render_cli", "orbit");
  const fs::path model = WriteModel(dir);
  auto r =
      testing::RunSatsplat(fmt::format("render {} --out {} --orbit 3 --elevation 45 --sun-time "
                                       "2019-06-01T16:00:00 --size 24",
                                       model.string(), (dir / "orbit").string()));
  ASSERT_EQ(r.status, 0) << r.err;
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(fs::exists(dir / "orbit" / fmt::format("view_{:03d}.png", k)));
  EXPECT_FALSE(fs::exists(dir / "orbit" / "altitude"));  // oblique: no altitude GeoTIFF
  const json orbit = json::parse(ReadTextFile(dir / "orbit" / "render.json"));
  EXPECT_DOUBLE_EQ(orbit.at("views").at(1).at("azimuth_deg").get<double>(), 120.0);
  // The same views again from the orbit's render.json: the same cameras and sun, the same pixels.
  r = testing::RunSatsplat(fmt::format("render {} --out {} --cameras {}", model.string(), (dir / "again").string(),
                                       (dir / "orbit" / "render.json").string()));
  ASSERT_EQ(r.status, 0) << r.err;
  for (int k = 0; k < 3; ++k) {
    const std::string png = fmt::format("view_{:03d}.png", k);
    EXPECT_EQ(ReadTextFile(dir / "again" / png), ReadTextFile(dir / "orbit" / png)) << png;
  }
  const json again = json::parse(ReadTextFile(dir / "again" / "render.json"));
  EXPECT_EQ(again.at("views").at(2).at("W"), orbit.at("views").at(2).at("W"));
  EXPECT_EQ(again.at("sun"), orbit.at("sun"));
  r = testing::RunSatsplat(
      fmt::format("render {} --out {} --view 10,60,4 --zoom-steps 3", model.string(), (dir / "zoom").string()));
  ASSERT_EQ(r.status, 0) << r.err;
  const json zoom = json::parse(ReadTextFile(dir / "zoom" / "render.json"));
  EXPECT_NEAR(zoom.at("views").at(1).at("zoom").get<double>(), 2.0, 1e-12);
  r = testing::RunSatsplat(fmt::format("render {} --out {} --image img", model.string(), (dir / "img").string()));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir / "img" / "img.png"));
}

TEST(RenderCli, TruthOrthoViewIsTheTruthDsm) {
  const testing::SynthScene scene = testing::MakeSynthScene("render_cli", "tiny", 1);
  const fs::path out = scene.dir.parent_path() / "truth";
  const auto r = testing::RunSatsplat(
      fmt::format("render --truth {} --out {} --view 0,90,1 --sun 120,60", scene.dir.string(), out.string()));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::exists(out / "view_000.png"));
  // At zoom 1 and 0.5 m the default ortho view's pixels are the truth DSM's (pixel centres on cell centres).
  const io::Image view = io::RasterFile(out / "altitude" / "view_000.tif").Read();
  const io::Image dsm = io::RasterFile(scene.dir / (scene.aoi + "_DSM.tif")).Read();
  ASSERT_EQ(view.width, dsm.width);
  ASSERT_EQ(view.height, dsm.height);
  int equal = 0;
  for (std::size_t i = 0; i < dsm.data.size(); ++i) equal += std::abs(view.data[i] - dsm.data[i]) < 1e-3 ? 1 : 0;
  EXPECT_GT(equal, int(0.9 * double(dsm.data.size())));  // all but the pixels on walls and gables
}

// The truth at a model's cameras is clipped to the model's box: transparent where a pixel sees the scene
// outside the tile, so that `eval images` scores what the tile's model can show and nothing else.
TEST(RenderCli, TruthAtAModelsCamerasIsClippedToItsBox) {
  const testing::SynthScene scene = testing::MakeSynthScene("render_cli_clip", "tiny", 1);
  const fs::path dir = scene.dir.parent_path();
  const fs::path model = WriteModel(dir);  // box_in_tile x, y in [-8, 8] m
  auto r = testing::RunSatsplat(fmt::format("render {} --out {} --view 0,90,1 --size 64 --gsd 0.5", model.string(),
                                            (dir / "model_views").string()));
  ASSERT_EQ(r.status, 0) << r.err;
  const json views = json::parse(ReadTextFile(dir / "model_views" / "render.json"));
  EXPECT_NEAR(views.at("box_utm_h").at("min").at(0).get<double>(), kOrigin.x() - 8, 1e-9);
  EXPECT_FALSE(views.at("clipped_to_box").get<bool>());
  r = testing::RunSatsplat(fmt::format("render --truth {} --out {} --cameras {}", scene.dir.string(),
                                       (dir / "truth_views").string(),
                                       (dir / "model_views" / "render.json").string()));
  ASSERT_EQ(r.status, 0) << r.err;
  const json truth = json::parse(ReadTextFile(dir / "truth_views" / "render.json"));
  EXPECT_TRUE(truth.at("clipped_to_box").get<bool>());
  // Ortho at 0.5 m around the box's centre: 32 x 32 of the 64 x 64 pixel centres lie inside +-8 m.
  EXPECT_NEAR(truth.at("views").at(0).at("inside_box_fraction").get<double>(), 1024.0 / 4096.0, 1e-12);
  const io::RasterFile png(dir / "truth_views" / "view_000.png");
  ASSERT_EQ(png.bands(), 4);
  const io::Image rgba = png.Read();
  EXPECT_EQ(rgba.at(3, 32, 32), 255.0f);  // the centre: inside
  EXPECT_EQ(rgba.at(3, 2, 2), 0.0f);      // a corner: outside the box
  const fs::path report = dir / "scores.json";
  r = testing::RunSatsplat(fmt::format("eval images --pred {} --ref {} --json {}", (dir / "model_views").string(),
                                       (dir / "truth_views").string(), report.string()));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(json::parse(ReadTextFile(report)).at("images").at(0).at("valid_pixels").get<int>(), 1024);
}

// A training view rendered by `render --image` is byte for byte the tile job's renders/<image>.png.
TEST(RenderCli, TrainingImageIsTheTileJobsRender) {
  const testing::SynthScene scene = testing::MakeSynthScene("render_cli_job", "tiny", 2);
  const fs::path job = scene.dir.parent_path() / "job";
  auto r = testing::RunSatsplat(
      fmt::format("--log-level warn reconstruct {} --out {} --init-dsm {} --set "
                  "optimise.iterations=4 --set refine.enabled=false --set export.renders=true",
                  scene.dir.string(), job.string(), scene.init_dsm.string()));
  ASSERT_EQ(r.status, 0) << r.err;
  int compared = 0;
  for (const auto& e : fs::directory_iterator(job / "renders")) {
    const std::string name = e.path().stem().string();
    const fs::path out = scene.dir.parent_path() / ("img_" + name);
    r = testing::RunSatsplat(
        fmt::format("render {} --out {} --image {}", (job / "model.h5").string(), out.string(), name));
    ASSERT_EQ(r.status, 0) << r.err;
    EXPECT_EQ(ReadTextFile(out / (name + ".png")), ReadTextFile(e.path())) << name;
    if (++compared == 3) break;
  }
  EXPECT_EQ(compared, 3);
}

TEST(RenderCli, BadInputsAreOneErrorAndWriteNothing) {
  const fs::path dir = testing::FreshDir("render_cli", "bad");
  const fs::path model = WriteModel(dir);
  const std::string m = model.string(), out = (dir / "out").string();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {fmt::format("render {} --out {} --view 0,45,1", (dir / "missing.h5").string(), out), "no model file"},
      {fmt::format("render {} --out {} --view 0,45", m, out), "needs 3 comma-separated numbers"},
      {fmt::format("render {} --out {} --view a,45,1", m, out), "is not a number"},
      {fmt::format("render {} --out {} --view 0,45,0", m, out), "zoom must be positive"},
      {fmt::format("render {} --out {} --view 0,45,-1", m, out), "zoom must be positive"},
      {fmt::format("render {} --out {} --view 0,0,1", m, out), "elevation must be in (0, 90]"},
      {fmt::format("render {} --out {} --view 0,91,1", m, out), "elevation must be in (0, 90]"},
      {fmt::format("render {} --out {} --orbit 3", m, out), "needs --elevation"},
      {fmt::format("render {} --out {} --orbit 3 --elevation 0", m, out), "elevation must be in (0, 90]"},
      {fmt::format("render {} --out {} --sun-time yesterday", m, out), "is not a UTC date"},
      {fmt::format("render {} --out {} --sun 0,-5", m, out), "above the horizon"},
      {fmt::format("render {} --out {} --image nope", m, out), "no training image 'nope'"},
      {fmt::format("render --truth {} --out {}", dir.string(), out), "synth_truth.json"},
      {fmt::format("render --out {}", out), "either MODEL or --truth"},
      {fmt::format("render {} --out {} --cameras {} --view 0,45,1", m, out, (dir / "views.json").string()),
       "--cameras takes the views"},
      {fmt::format("render {} --out {} --cameras {}", m, out, (dir / "views.json").string()),
       "not a satsplat-render file"},
      {fmt::format("render {} --out {} --view 0,45,1 --backend gpu", m, out),
       "render: --backend expects auto, cpu or cuda, got 'gpu'"},
  };
  for (const auto& [args, expect] : cases) {
    const auto r = testing::RunSatsplat(args);
    EXPECT_EQ(r.status, 1) << args << "\n" << r.err;
    EXPECT_NE(r.err.find(expect), std::string::npos) << args << "\n" << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << "\n" << r.err;
    EXPECT_FALSE(fs::exists(out)) << args;
  }
  // Nothing half-written beside the output either.
  for (const auto& e : fs::directory_iterator(dir)) {
    EXPECT_EQ(e.path().filename().string().find(".out.partial"), std::string::npos) << e.path();
  }
  // An output folder that holds something is refused.
  fs::create_directories(out);
  WriteTextAtomically(fs::path(out) / "keep.txt", "x");
  const auto r = testing::RunSatsplat(fmt::format("render {} --out {} --view 0,45,1", m, out));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("not an empty folder"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace satsplat
