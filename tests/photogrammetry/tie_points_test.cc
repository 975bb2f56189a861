#include "photogrammetry/tie_points.h"

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <vector>

#include "photogrammetry/bias_adjustment.h"
#include "synth_tile.h"
#include "test_util.h"
#include "util/error.h"
#include "util/options.h"
#include "util/rng.h"

namespace satsplat::photogrammetry {
namespace {
namespace fs = std::filesystem;

const testing::SynthScene& Scene() {
  static const testing::SynthScene scene = testing::MakeSynthScene("tiepoints", "tiny", 5);
  return scene;
}
const testing::SynthTile& Tile() {
  static const testing::SynthTile tile = testing::ReadSynthTile(Scene());
  return tile;
}
const TiePointResult& Result() {
  static const TiePointResult r = [] {
    const auto t0 = std::chrono::steady_clock::now();
    TiePointResult res = FindTiePoints(Tile().dataset.images, Tile().frame, Tile().box, {}, "tiny");
    spdlog::info("tie points on tiny: {:.2f} s",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    return res;
  }();
  return r;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Copies of the images with the pixels replaced by `pixel(image, band, row, col)`, in `dir`, as `type`.
template <typename Fn>
std::vector<io::SatImage> RewrittenImages(const fs::path& dir, io::SampleType type, int bands, Fn&& pixel) {
  std::vector<io::SatImage> out;
  for (const io::SatImage& im : Tile().dataset.images) {
    const io::RasterFile src(im.image_path);
    const io::Image in = src.Read();
    io::Image img(in.width, in.height, bands);
    for (int b = 0; b < bands; ++b)
      for (int r = 0; r < in.height; ++r)
        for (int c = 0; c < in.width; ++c) img.at(b, r, c) = pixel(in, b, r, c);
    io::GeoTiffOptions o;
    o.type = type;
    o.rpc = im.rpc;
    io::SatImage copy = im;
    copy.image_path = dir / (im.name + ".tif");
    copy.bands = bands;
    copy.bits_per_sample = type == io::SampleType::kUInt16 ? 16 : 8;
    io::WriteGeoTiff(copy.image_path, img, o);
    out.push_back(copy);
  }
  return out;
}

TEST(TiePoints, EveryImageHasTiePointsAndTheyTriangulateOntoTheTruthDsm) {
  const TiePointResult& r = Result();
  const auto& images = Tile().dataset.images;
  ASSERT_EQ(r.observations.size(), images.size());
  int long_tracks = 0;
  for (std::size_t i = 0; i < images.size(); ++i) {
    EXPECT_GT(r.features[i], 100) << images[i].name;
    EXPECT_GE(r.observations[i], 20) << images[i].name;
    spdlog::info("{}: window {}x{}, {} features, {} observations", images[i].name, r.windows[i].width,
                 r.windows[i].height, r.features[i], r.observations[i]);
  }
  for (const Track& t : r.tracks) {
    ASSERT_GE(t.observations.size(), 2u);
    for (std::size_t j = 1; j < t.observations.size(); ++j)
      ASSERT_LT(t.observations[j - 1].image, t.observations[j].image) << "one observation per image, in order";
    long_tracks += t.observations.size() >= 4;
  }
  EXPECT_GT(long_tracks, 50);
  for (const PairStats& p : r.pairs)
    if (p.inliers > 0) {
      EXPECT_LT(p.inlier_rms_px, TiePointOptions{}.ransac_threshold_px);
    }

  // Unbiased RPCs: the tracks' intersections lie on the scene. A two-view track of a small intersection angle
  // turns a third of a pixel into metres of height, so the tracks of three or more views are judged, by the
  // median and by a fraction (points on roof edges match the roof or the ground within a cell: HeightErrorAt).
  // Random matches inside the search areas would spread over the 39 m altitude range.
  std::vector<const geo::RpcModel*> rpcs;
  for (const io::SatImage& im : images) rpcs.push_back(&im.rpc);
  std::vector<double> dz, rms;
  int near = 0;
  for (const Track& t : r.tracks) {
    if (t.observations.size() < 3) continue;
    double e = 0;
    const Eigen::Vector3d llh = IntersectTrack(rpcs, t, Tile().frame.origin().z(), nullptr, &e);
    const Eigen::Vector3d p = Tile().frame.TileFromLonLatH(llh);
    const double err = Tile().HeightErrorAt(p);
    if (!std::isfinite(err)) continue;  // outside the truth DSM (the window's margin)
    dz.push_back(err);
    near += err < 1.0;
    rms.push_back(e);
  }
  ASSERT_GT(dz.size(), 50u);
  const double med = Median(dz);
  spdlog::info(
      "{} tracks, {} of 3+ views over the truth DSM: median height error {:.3f} m, {:.1f} % within 1 m, "
      "median track RMS {:.3f} px",
      r.tracks.size(), dz.size(), med, 100.0 * near / double(dz.size()), Median(rms));
  EXPECT_LT(med, 0.3);
  EXPECT_GT(double(near) / double(dz.size()), 0.75);
  EXPECT_LT(Median(rms), 0.3);
}

// The median reprojection RMS of the tracks of 3+ views intersected through the (unbiased) RPCs.
double MedianTrackRms(const TiePointResult& r) {
  std::vector<const geo::RpcModel*> rpcs;
  for (const io::SatImage& im : Tile().dataset.images) rpcs.push_back(&im.rpc);
  std::vector<double> rms;
  for (const Track& t : r.tracks) {
    if (t.observations.size() < 3) continue;
    double e = 0;
    IntersectTrack(rpcs, t, Tile().frame.origin().z(), nullptr, &e);
    rms.push_back(e);
  }
  return Median(rms);
}

TEST(TiePoints, SubPixelRefinementTightensTheTracks) {
  TiePointOptions o;
  o.refine_patch_radius_px = 0;
  const TiePointResult raw = FindTiePoints(Tile().dataset.images, Tile().frame, Tile().box, o, "tiny");
  EXPECT_EQ(raw.refined_observations, 0);
  const double refined = MedianTrackRms(Result()), sift = MedianTrackRms(raw);
  spdlog::info("median track RMS: {:.3f} px from SIFT, {:.3f} px refined", sift, refined);
  EXPECT_GT(Result().refined_observations, 0);
  EXPECT_LT(refined, 0.7 * sift);
}

TEST(TiePoints, AreDeterministic) {
  const TiePointResult again = FindTiePoints(Tile().dataset.images, Tile().frame, Tile().box, {}, "tiny");
  const TiePointResult& r = Result();
  ASSERT_EQ(again.tracks.size(), r.tracks.size());
  for (std::size_t k = 0; k < r.tracks.size(); ++k) {
    ASSERT_EQ(again.tracks[k].observations.size(), r.tracks[k].observations.size());
    for (std::size_t j = 0; j < r.tracks[k].observations.size(); ++j) {
      EXPECT_EQ(again.tracks[k].observations[j].image, r.tracks[k].observations[j].image);
      EXPECT_EQ(again.tracks[k].observations[j].pixel, r.tracks[k].observations[j].pixel);
    }
  }
}

TEST(TiePoints, SixteenBitSingleBandImagesWork) {
  const fs::path dir = testing::FreshDir("tiepoints", "uint16_" + std::to_string(::getpid()));
  // A 12-bit-like range: the band mean times 16 plus an offset, as a Pleiades panchromatic delivery.
  const auto images = RewrittenImages(dir, io::SampleType::kUInt16, 1, [](const io::Image& in, int, int r, int c) {
    float m = 0;
    for (int b = 0; b < in.bands; ++b) m += in.at(b, r, c) / float(in.bands);
    return 300.0f + 16.0f * m;
  });
  const io::RasterFile check(images[0].image_path);
  ASSERT_EQ(check.bits_per_sample(), 16);
  ASSERT_EQ(check.bands(), 1);
  const TiePointResult r = FindTiePoints(images, Tile().frame, Tile().box, {}, "tiny16");
  for (std::size_t i = 0; i < images.size(); ++i) EXPECT_GE(r.observations[i], 20) << images[i].name;
  // The same band mean stretched the same way: about as many tracks as from the 8-bit RGB images.
  EXPECT_GT(double(r.tracks.size()), 0.8 * double(Result().tracks.size()));
  fs::remove_all(dir);
}

TEST(TiePoints, TexturelessImagesFailNamingTheTileAndImages) {
  const fs::path dir = testing::FreshDir("tiepoints", "flat_" + std::to_string(::getpid()));
  const auto images =
      RewrittenImages(dir, io::SampleType::kByte, 3, [](const io::Image&, int, int, int) { return 128.0f; });
  try {
    FindTiePoints(images, Tile().frame, Tile().box, {}, "T_3_4");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("tile T_3_4"), std::string::npos) << m;
    EXPECT_NE(m.find("no tie points"), std::string::npos) << m;
    EXPECT_NE(m.find(images[0].name), std::string::npos) << m;
  }
  fs::remove_all(dir);
}

TEST(TiePoints, FewerThanTwoImagesFail) {
  const std::vector<io::SatImage> one{Tile().dataset.images[0]};
  try {
    FindTiePoints(one, Tile().frame, Tile().box, {}, "T_0_0");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("at least 2 images"), std::string::npos) << e.what();
  }
}

TEST(TiePoints, ABoxOutsideTheImagesFailsNamingTheImage) {
  geo::Box3 far = Tile().box;
  far.min.x() += 5000, far.max.x() += 5000;
  try {
    FindTiePoints(Tile().dataset.images, Tile().frame, far, {}, "T_9_9");
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(Tile().dataset.images[0].name), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("outside"), std::string::npos) << e.what();
  }
}

TEST(TiePoints, WindowHoldsTheBoxAndStaysInsideTheImage) {
  const io::SatImage& im = Tile().dataset.images[0];
  const PixelWindow w = TileWindow(im, Tile().frame, Tile().box, 0);
  for (double fx : {0.0, 0.5, 1.0})
    for (double fy : {0.0, 0.5, 1.0})
      for (double fz : {0.0, 1.0}) {
        const Eigen::Vector3d p =
            Tile().box.min + Eigen::Vector3d(fx, fy, fz).cwiseProduct(Tile().box.max - Tile().box.min);
        const Eigen::Vector2d px = im.rpc.Project(Tile().frame.LonLatHFromTile(p));
        EXPECT_GE(px.x(), w.col0 - 1e-9);
        EXPECT_LE(px.x(), w.col0 + w.width);
        EXPECT_GE(px.y(), w.row0 - 1e-9);
        EXPECT_LE(px.y(), w.row0 + w.height);
      }
  const PixelWindow big = TileWindow(im, Tile().frame, Tile().box, 1e6);
  EXPECT_EQ(big.col0, 0);
  EXPECT_EQ(big.row0, 0);
  EXPECT_EQ(big.width, im.width);
  EXPECT_EQ(big.height, im.height);
}

TEST(Stretch, MapsThePercentilesOfTheBandMeanTo0And255) {
  // Two bands whose mean runs 0..999 over 1000 pixels; pixel 0 is nodata.
  io::Image w(1000, 1, 2);
  for (int c = 0; c < 1000; ++c) w.at(0, 0, c) = float(2 * c), w.at(1, 0, c) = 0;
  w.at(0, 0, 0) = -1, w.at(1, 0, 0) = -1;
  const Stretched s = StretchTo8Bit(w, -1.0, 1, 99);
  EXPECT_EQ(s.valid[0], 0);
  EXPECT_EQ(s.valid[1], 255);
  // Valid means 1..999 (999 values): 1 % is rank round(0.01 * 998) = 10 -> mean 11; 99 % is rank 988 -> 989.
  EXPECT_EQ(s.pixels[11], 0);
  EXPECT_EQ(s.pixels[5], 0);
  EXPECT_EQ(s.pixels[989], 255);
  EXPECT_EQ(s.pixels[999], 255);
  EXPECT_EQ(s.pixels[500], std::lround((500.0 - 11) / (989 - 11) * 255));
  // A constant window is black.
  const Stretched flat = StretchTo8Bit(io::Image(10, 10, 1, 7.0f), std::nullopt, 0.5, 99.5);
  EXPECT_TRUE(std::all_of(flat.pixels.begin(), flat.pixels.end(), [](std::uint8_t v) { return v == 0; }));
}

TEST(AffineFundamental, FitsTwoAffineCamerasExactly) {
  // Two affine cameras of a scene, points projected without noise: every correspondence is on its epipolar line.
  splat::AffineCamera a, b;
  a.W << 2.0, 0.1, 0.3, -0.05, -2.0, 0.6;
  a.b << 500, 400;
  b.W << 1.9, -0.2, -0.7, 0.15, -2.1, 0.4;
  b.b << 480, 420;
  Rng rng(3);
  std::vector<Eigen::Vector2d> pa, pb;
  for (int k = 0; k < 30; ++k) {
    const Eigen::Vector3d p(rng.Uniform(-50, 50), rng.Uniform(-50, 50), rng.Uniform(0, 30));
    pa.push_back(a.Project(p));
    pb.push_back(b.Project(p));
  }
  const Eigen::Matrix3d F = FitAffineFundamental(pa, pb);
  EXPECT_EQ(F(0, 0), 0);
  EXPECT_EQ(F(1, 1), 0);
  for (std::size_t k = 0; k < pa.size(); ++k) EXPECT_LT(AffineEpipolarDistance(F, pa[k], pb[k]), 1e-9);
  // A point moved 3 px across the epipolar line of b: the distance in b is 3 px (a hand computation: the line
  // F x_a = (F02, F12, F20 u + F21 v + F22) has normal (F02, F12)).
  const Eigen::Vector2d n = Eigen::Vector2d(F(0, 2), F(1, 2)).normalized();
  const double da = 3.0 * std::hypot(F(0, 2), F(1, 2)) / std::hypot(F(2, 0), F(2, 1));
  EXPECT_NEAR(AffineEpipolarDistance(F, pa[0], pb[0] + 3.0 * n), std::max(3.0, da), 1e-9);
  // Four points on one line are degenerate.
  const std::vector<Eigen::Vector2d> line{{0, 0}, {1, 1}, {2, 2}, {3, 3}};
  EXPECT_THROW(FitAffineFundamental(line, line), Error);
}

TEST(TiePointOptions, CheckNamesTheKey) {
  TiePointOptions o;
  o.Check();
  o.ratio = 1.5;
  try {
    o.Check();
    ADD_FAILURE() << "no error";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "ratio");
  }
  o = {};
  o.stretch_low_percent = 99.9;
  EXPECT_THROW(o.Check(), OptionError);
  o = {};
  o.min_pair_inliers = 3;
  EXPECT_THROW(o.Check(), OptionError);
}

}  // namespace
}  // namespace satsplat::photogrammetry
