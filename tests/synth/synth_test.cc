#include "synth/synth.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "geo/frame.h"
#include "geo/sun.h"
#include "io/dataset.h"
#include "io/dataset_report.h"
#include "io/raster.h"
#include "synth/camera.h"
#include "synth/render.h"
#include "synth/scene.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::synth {
namespace {
namespace fs = std::filesystem;

// Per test process: ctest runs the tests of this binary in parallel processes.
fs::path Out(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_synth_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  return d;
}

// One tiny scene for the whole suite (a few seconds to make).
const fs::path& TinyScene() {
  static const fs::path dir = [] {
    SynthOptions o;
    o.preset = "tiny";
    o.seed = 7;
    o.out = Out("tiny_a");
    Synthesize(o);
    return o.out;
  }();
  return dir;
}

TEST(Synth, TinyReadsBackAsDfc2019WithTruth) {
  const io::Dataset ds = io::ReadDataset(TinyScene());
  EXPECT_EQ(ds.layout, io::DatasetLayout::kDfc2019);
  EXPECT_EQ(ds.aoi, "SYN_007");
  ASSERT_EQ(ds.images.size(), 12u);
  ASSERT_TRUE(ds.truth_dsm && ds.truth_dsm_txt && ds.truth_cls);
  for (const auto& im : ds.images) {
    EXPECT_TRUE(im.acquisition_time);
    EXPECT_TRUE(im.sun_azimuth_deg && im.sun_elevation_deg);
    EXPECT_EQ(im.bands, 3);
    EXPECT_GT(im.width, 100);
    EXPECT_LT(im.width, 220);
  }
  const io::DsmGridInfo g = io::ReadDsmTxt(*ds.truth_dsm_txt);
  EXPECT_EQ(g.size, 128);
  EXPECT_DOUBLE_EQ(g.gsd, 0.5);
  const io::DatasetReport r = io::BuildDatasetReport(ds);
  for (const auto& ir : r.images) {
    // Metadata sun angles are the solar model's at the site and time.
    EXPECT_NEAR(*ir.sun_computed_elevation_deg, *ir.sun_elevation_deg, 0.05);
    EXPECT_GE(ir.incidence_zenith_deg, 4.5);
    EXPECT_LE(ir.incidence_zenith_deg, 35.5);
    EXPECT_LT(ir.affine_rms_px, 0.1);
  }
  // The Sat-NeRF layout beside it reads the same images.
  const io::Dataset sn = io::ReadDataset(TinyScene() / "satnerf");
  EXPECT_EQ(sn.layout, io::DatasetLayout::kSatNerf);
  ASSERT_EQ(sn.images.size(), 12u);
  EXPECT_FALSE(sn.images[0].image_path.empty());
  EXPECT_EQ(sn.test.size(), 2u);
  EXPECT_EQ(sn.train.size(), 10u);
}

TEST(Synth, RpcFitResidualBelowOneHundredthPixel) {
  const auto truth = nlohmann::json::parse(ReadTextFile(TinyScene() / "synth_truth.json"));
  for (const auto& im : truth["images"]) EXPECT_LT(im["rpc_fit_max_px"].get<double>(), 0.01) << im["name"];
}

TEST(Synth, SameSeedGivesByteIdenticalFiles) {
  SynthOptions o;
  o.preset = "tiny";
  o.seed = 7;
  o.out = Out("tiny_b");
  Synthesize(o);
  std::vector<fs::path> files;
  for (const auto& e : fs::recursive_directory_iterator(TinyScene())) {
    if (e.is_regular_file()) files.push_back(fs::relative(e.path(), TinyScene()));
  }
  EXPECT_GT(files.size(), 30u);
  for (const auto& f : files) {
    ASSERT_TRUE(fs::exists(o.out / f)) << f;
    EXPECT_EQ(ReadTextFile(TinyScene() / f), ReadTextFile(o.out / f)) << f;
  }
}

TEST(Synth, TruthDsmIsTheSceneAndInitDsmIsDegraded) {
  io::RasterFile truth(TinyScene() / "SYN_007_DSM.tif");
  io::RasterFile init(TinyScene() / "init" / "SYN_007_DSM_init.tif");
  io::RasterFile cls(TinyScene() / "SYN_007_CLS.tif");
  ASSERT_TRUE(truth.georeference());
  EXPECT_EQ(truth.georeference()->epsg, 32617);
  const io::Image t = truth.Read(), i = init.Read(), c = cls.Read();
  const Scene scene = GenerateScene(PresetByName("tiny"), 7);
  const double half = scene.half_aoi();
  EXPECT_EQ(t.at(0, 10, 20), scene.height.HeightAt(-half + 20.5 * 0.5, half - 10.5 * 0.5));
  int buildings = 0, holes = 0;
  double mad = 0;
  int valid = 0;
  for (std::size_t k = 0; k < t.data.size(); ++k) {
    buildings += c.data[k] == 6;
    if (i.data[k] == -9999.0f) {
      ++holes;
      continue;
    }
    mad += std::abs(i.data[k] - t.data[k]);
    ++valid;
  }
  EXPECT_GT(buildings, int(t.data.size() / 20));
  EXPECT_GT(holes, 0);
  mad /= valid;
  EXPECT_GT(mad, 0.3);  // degraded ...
  EXPECT_LT(mad, 4.0);  // ... but still a usable initialisation
}

TEST(Synth, LitOrShadowedAgreesWithADirectRayTest) {
  const Scene scene = GenerateScene(PresetByName("tiny"), 3);
  const DatedSurface surface{scene.height, scene.albedo};
  const double half = scene.half_aoi();
  const SatelliteCamera cam =
      MakeSatelliteCamera({0, 0, -20}, 20.0, 110.0, 3.0, 0.5, {-half, -half, -30}, {half, half, 30}, 4);
  ViewConditions cond;
  cond.sun_dir_in_tile = geo::SunDirection(150.0, 40.0);
  cond.samples_per_axis = 1;
  const RenderedView view = RenderView(scene, surface, cam, cond);
  int shadowed = 0, checked = 0;
  for (int row = 3; row < cam.height; row += 7) {
    for (int col = 5; col < cam.width; col += 7) {
      const Eigen::Vector3d d = cam.RayDirection(Eigen::Vector2d(col, row));
      const Eigen::Vector3d o = cam.centre + (scene.height.max_height() + 1.0 - cam.centre.z()) / d.z() * d;
      // Direct test: march to the surface, then towards the sun, in small steps.
      Eigen::Vector3d p = o;
      constexpr double kStep = 0.01;
      while (p.z() > scene.height.HeightAt(p.x(), p.y())) p += kStep * d;
      bool blocked = false;
      for (Eigen::Vector3d q = p - kStep * d + 0.02 * cond.sun_dir_in_tile; q.z() < scene.height.max_height();
           q += kStep * cond.sun_dir_in_tile) {
        if (q.z() < scene.height.HeightAt(q.x(), q.y()) - Heightfield::kShadowToleranceM) {
          blocked = true;
          break;
        }
      }
      const float lit = view.lit[std::size_t(row) * cam.width + col];
      checked += 1;
      shadowed += blocked;
      EXPECT_EQ(lit < 0.5f, blocked) << "pixel " << col << "," << row;
    }
  }
  EXPECT_GT(checked, 200);
  EXPECT_GT(shadowed, 10);
}

double Pearson(const std::vector<float>& a, const std::vector<float>& b) {
  double ma = 0, mb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
  ma /= double(a.size()), mb /= double(b.size());
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb), saa += (a[i] - ma) * (a[i] - ma), sbb += (b[i] - mb) * (b[i] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}

TEST(Synth, EveryImageHasAMonocularDepthMapThatFollowsItsRange) {
  const io::Dataset ds = io::ReadDataset(TinyScene());
  for (const auto& im : ds.images) {
    ASSERT_FALSE(im.depth_path.empty()) << im.name;
    io::RasterFile f(im.depth_path);
    EXPECT_EQ(f.width(), im.width);
    EXPECT_EQ(f.height(), im.height);
  }
  // The range of one view against its simulated monocular depth: the same structure up to scale and shift
  // without degradations, close to it with the defaults, and further from it than the undegraded map.
  const Scene scene = GenerateScene(PresetByName("tiny"), 3);
  const double half = scene.half_aoi();
  const SatelliteCamera cam =
      MakeSatelliteCamera({0, 0, -20}, 25.0, 200.0, 0.0, 0.5, {-half, -half, -30}, {half, half, 30}, 4);
  ViewConditions cond;
  cond.samples_per_axis = 1;
  const RenderedView v = RenderView(scene, DatedSurface{scene.height, scene.albedo}, cam, cond);
  // A roof is nearer to the satellite than the ground around it: the range spans tens of metres.
  const auto [lo, hi] = std::minmax_element(v.range_m.begin(), v.range_m.end());
  EXPECT_GT(*hi - *lo, 10.0f);
  MonoDepthOptions exact;
  exact.blur_px = exact.tilt_fraction = exact.bowl_fraction = exact.noise_fraction = 0;
  const io::Image d0 = SimulateMonoDepth(v.range_m, cam.width, cam.height, 3, exact);
  EXPECT_NEAR(Pearson(d0.data, v.range_m), 1.0, 1e-6);
  const io::Image d1 = SimulateMonoDepth(v.range_m, cam.width, cam.height, 3);
  const double r1 = Pearson(d1.data, v.range_m);
  EXPECT_GT(r1, 0.9);
  EXPECT_LT(r1, 0.9999);
  EXPECT_EQ(SimulateMonoDepth(v.range_m, cam.width, cam.height, 3).data, d1.data);  // deterministic
  EXPECT_THROW(SimulateMonoDepth(v.range_m, cam.width + 1, cam.height, 3), Error);
}

// `satsplat synth --no-mono-depth`: no depth folder, the dataset has no depth maps, and every other file is the
// same as with them (the simulated depth draws from its own generator).
TEST(Synth, WithoutMonocularDepthWritesTheSameSceneWithoutDepthMaps) {
  SynthOptions o;
  o.preset = "tiny";
  o.seed = 7;
  o.mono_depth = false;
  o.out = Out("tiny_no_depth");
  Synthesize(o);
  EXPECT_FALSE(fs::exists(o.out / "depth"));
  const io::Dataset ds = io::ReadDataset(o.out);
  ASSERT_EQ(ds.images.size(), 12u);
  for (const auto& im : ds.images) EXPECT_TRUE(im.depth_path.empty()) << im.name;
  int compared = 0;
  for (const auto& e : fs::recursive_directory_iterator(TinyScene())) {
    if (!e.is_regular_file()) continue;
    const fs::path f = fs::relative(e.path(), TinyScene());
    if (*f.begin() == "depth") continue;
    ASSERT_TRUE(fs::exists(o.out / f)) << f;
    EXPECT_EQ(ReadTextFile(TinyScene() / f), ReadTextFile(o.out / f)) << f;
    ++compared;
  }
  EXPECT_GT(compared, 30);
}

TEST(Synth, RefusesANonEmptyOutputAndLeavesNothingHalfWritten) {
  const fs::path d = Out("busy");
  fs::create_directories(d);
  WriteTextAtomically(d / "keep.txt", "x");
  SynthOptions o;
  o.out = d;
  EXPECT_THROW(Synthesize(o), FileError);
  EXPECT_EQ(ReadTextFile(d / "keep.txt"), "x");
  o.preset = "huge";
  o.out = Out("bad_preset");
  EXPECT_THROW(Synthesize(o), Error);
  EXPECT_FALSE(fs::exists(o.out));
  for (const auto& e : fs::directory_iterator(fs::temp_directory_path())) {
    EXPECT_EQ(e.path().filename().string().find(o.out.filename().string()), std::string::npos) << e.path();
  }
}

}  // namespace
}  // namespace satsplat::synth
