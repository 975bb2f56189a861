// Truth views: the true scene (no cars, no noise) at a training image's camera and conditions is that image, up
// to the cars, the noise and the affine approximation of its RPC.

#include "synth/truth_view.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <iostream>
#include <nlohmann/json.hpp>

#include "eval/image_metrics.h"
#include "geo/affine.h"
#include "geo/frame.h"
#include "geo/sun.h"
#include "io/raster.h"
#include "synth_scene.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::synth {
namespace {

// PSNR (dB) of the truth render against the synthetic image, both on [0, 1]. The image has cars (25 per hectare
// on the roads, with their shadows), 1 DN of noise and 8-bit quantisation, the render has none: 23.7 dB measured
// on tiny seed 3, image 1; 22 dB leaves room. The same render 2 px off scores lower (kMinAlignmentGainDb).
constexpr double kMinTruthPsnrDb = 22.0;
constexpr double kMinAlignmentGainDb = 1.5;  // measured 23.7 vs 21.1 dB

TEST(TruthView, AtATrainingCameraItResemblesTheImage) {
  const testing::SynthScene s = testing::MakeSynthScene("truth_view", "tiny", 3);
  const TruthScene truth = LoadTruthScene(s.dir);
  const nlohmann::json j = nlohmann::json::parse(ReadTextFile(s.dir / "synth_truth.json"));
  const nlohmann::json& im = j.at("images").at(0);
  const std::string name = im.at("name");
  const io::RasterFile raster(s.dir / (name + ".tif"));
  const geo::TileFrame frame(*geo::UtmZoneOfEpsg(truth.utm_epsg), truth.origin_utm_h);
  const double half = truth.scene.half_aoi() + truth.scene.preset.margin_m;
  geo::Box3 box;
  box.min = Eigen::Vector3d(-half, -half, j.at("altitude_range_m").at(0).get<double>());
  box.max = Eigen::Vector3d(half, half, j.at("altitude_range_m").at(1).get<double>());
  const geo::AffineFit fit = geo::FitAffineCamera(raster.ReadRpc(), frame, box, raster.width(), raster.height());

  TruthViewOptions o;
  const double convergence = frame.MeridianConvergenceDeg(truth.site_lon_deg, truth.site_lat_deg);
  o.sun_dir_in_tile = geo::SunDirection(im.at("sun_azimuth_deg").get<double>() - convergence,
                                        im.at("sun_elevation_deg").get<double>());
  o.ambient = im.at("ambient");
  o.winter = im.at("winter");
  for (int c = 0; c < 3; ++c) {
    o.gain[c] = im.at("gain").at(c);
    o.bias[c] = im.at("bias").at(c);
  }
  const TruthView view = RenderTruthView(truth.scene, fit.camera, o);
  io::Image pred(view.rgb.width, view.rgb.height, 3), ref = raster.Read();
  for (std::size_t i = 0; i < pred.data.size(); ++i) {
    pred.data[i] = std::clamp(view.rgb.data[i], 0.0f, 1.0f);
    ref.data[i] /= 255.0f;
  }
  const double psnr = eval::Psnr(pred, ref, {});
  std::cout << "truth view at " << name << ": PSNR " << psnr << " dB (affine fit " << fit.rms_px << " px RMS)\n";
  EXPECT_GT(psnr, kMinTruthPsnrDb);
  splat::AffineCamera shifted = fit.camera;
  shifted.b += Eigen::Vector2d(2, 0);
  const TruthView off = RenderTruthView(truth.scene, shifted, o);
  for (std::size_t i = 0; i < pred.data.size(); ++i) pred.data[i] = std::clamp(off.rgb.data[i], 0.0f, 1.0f);
  const double psnr_off = eval::Psnr(pred, ref, {});
  std::cout << "2 px off: PSNR " << psnr_off << " dB\n";
  EXPECT_GT(psnr, psnr_off + kMinAlignmentGainDb);
  // Without the sun the same view is brighter (no shadows) and without noise.
  o.sun_dir_in_tile.reset();
  const TruthView lit = RenderTruthView(truth.scene, fit.camera, o);
  double sum_shadowed = 0, sum_lit = 0;
  for (std::size_t i = 0; i < lit.rgb.data.size(); ++i)
    sum_shadowed += view.rgb.data[i], sum_lit += lit.rgb.data[i];
  EXPECT_GT(sum_lit, sum_shadowed);
}

TEST(TruthView, AFolderWithoutTruthIsAFileError) {
  const auto dir = testing::FreshDir("truth_view", "empty");
  const std::string msg = testing::FileErrorOf([&] { LoadTruthScene(dir); });
  EXPECT_NE(msg.find("synth_truth.json"), std::string::npos) << msg;
}

}  // namespace
}  // namespace satsplat::synth
