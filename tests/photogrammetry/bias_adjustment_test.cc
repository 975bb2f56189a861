#include "photogrammetry/bias_adjustment.h"

#include <gtest/gtest.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <vector>

#include "geo/affine.h"
#include "photogrammetry/tie_points.h"
#include "synth_tile.h"
#include "test_util.h"
#include "util/error.h"
#include "util/options.h"
#include "util/rng.h"

namespace satsplat::photogrammetry {
namespace {
namespace fs = std::filesystem;

// The biases of the issue's check: `satsplat synth --rpc-bias-px 2`.
constexpr double kInjectedBiasPx = 2.0;
// The issue asks for 0.1 px relative to the gauge image, for every image: met on this scene (worst 0.086 px), and
// on 9 of 14 `tiny` and `small` seeds tried (docs/benchmarks.md, "RPC bias adjustment: recovery of injected
// biases"; the others' worst images are the most oblique ones with the fewest observations, up to 0.75 px).
// Without the second, Cauchy solve (refine_loss_scale_px = 0) this scene's worst image is at 0.117 px.
constexpr double kWorstRecoveryErrorPx = 0.1;
constexpr double kRmsRecoveryErrorPx = 0.1;

const testing::SynthTile& Tile() {
  static const testing::SynthTile tile =
      testing::ReadSynthTile(testing::MakeSynthScene("biasadj", "tiny", 5, kInjectedBiasPx));
  return tile;
}
const TiePointResult& Ties() {
  static const TiePointResult r = FindTiePoints(Tile().dataset.images, Tile().frame, Tile().box, {}, "tiny");
  return r;
}
const BiasAdjustmentReport& Adjusted() {
  static const BiasAdjustmentReport r = [] {
    const auto t0 = std::chrono::steady_clock::now();
    BiasAdjustmentReport rep = AdjustBiases(Tile().dataset.images, Ties().tracks, {});
    spdlog::info("bias adjustment on tiny: {:.2f} s",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    return rep;
  }();
  return r;
}

// Image-space translations cannot tell the true scene from the true scene shifted by any delta (every affine
// camera sees the shift as W_i delta): the corrections are right when t_i = -bias_i - W_i delta for one delta
// for all images (the gauge image has t = 0, so W_g delta = -bias_g). Returns the per-image residual of the
// least-squares delta.
std::vector<double> RecoveryErrors(const std::vector<Eigen::Vector2d>& t) {
  const auto& images = Tile().dataset.images;
  const Eigen::Index n = Eigen::Index(images.size());
  Eigen::MatrixXd M(2 * n, 3);
  Eigen::VectorXd y(2 * n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const io::SatImage& im = images[std::size_t(i)];
    M.middleRows<2>(2 * i) = geo::FitAffineCamera(im.rpc, Tile().frame, Tile().box, im.width, im.height).camera.W;
    y.segment<2>(2 * i) = -Tile().rpc_bias_px.at(im.name) - t[std::size_t(i)];
  }
  const Eigen::Vector3d delta = M.colPivHouseholderQr().solve(y);
  std::vector<double> e;
  for (Eigen::Index i = 0; i < n; ++i) e.push_back((M.middleRows<2>(2 * i) * delta - y.segment<2>(2 * i)).norm());
  return e;
}

TEST(BiasAdjustment, RecoversTheInjectedBiasesRelativeToTheGauge) {
  const BiasAdjustmentReport& r = Adjusted();
  const auto& images = Tile().dataset.images;
  ASSERT_EQ(r.corrections.images.size(), images.size());
  ASSERT_GE(r.gauge_image, 0);
  const io::SatImage& g = images[std::size_t(r.gauge_image)];
  std::vector<Eigen::Vector2d> t;
  for (std::size_t i = 0; i < images.size(); ++i) {
    const ImageCorrection& c = r.corrections.images[i];
    EXPECT_EQ(c.name, images[i].name);
    EXPECT_TRUE(c.adjusted) << c.name;
    EXPECT_TRUE(c.A.isIdentity()) << c.name;
    t.push_back(c.t);
  }
  const std::vector<double> e = RecoveryErrors(t);
  double worst = 0, sum2 = 0;
  for (std::size_t i = 0; i < images.size(); ++i) {
    const Eigen::Vector2d naive = (t[i] - t[std::size_t(r.gauge_image)]) +
                                  (Tile().rpc_bias_px.at(images[i].name) - Tile().rpc_bias_px.at(g.name));
    spdlog::info("{}{}: bias ({:.3f}, {:.3f}), t ({:.3f}, {:.3f}), error {:.4f} px (plain difference {:.3f} px)",
                 images[i].name, int(i) == r.gauge_image ? " (gauge)" : "",
                 Tile().rpc_bias_px.at(images[i].name).x(), Tile().rpc_bias_px.at(images[i].name).y(), t[i].x(),
                 t[i].y(), e[i], naive.norm());
    EXPECT_LT(e[i], kWorstRecoveryErrorPx) << images[i].name;
    worst = std::max(worst, e[i]);
    sum2 += e[i] * e[i];
  }
  const double rms = std::sqrt(sum2 / double(images.size()));
  spdlog::info(
      "bias recovery error: worst {:.4f} px, RMS over the images {:.4f} px; reprojection RMS {:.3f} -> "
      "{:.3f} px",
      worst, rms, r.rms_before_px, r.rms_after_px);
  EXPECT_LT(rms, kRmsRecoveryErrorPx);
  // The check can fail: leaving the biases uncorrected is far outside the bound.
  const std::vector<double> e0 =
      RecoveryErrors(std::vector<Eigen::Vector2d>(images.size(), Eigen::Vector2d::Zero()));
  EXPECT_GT(*std::max_element(e0.begin(), e0.end()), 0.5);
}

TEST(BiasAdjustment, ReprojectionErrorDropsAndTheGaugeIsTheMostNadirImage) {
  const BiasAdjustmentReport& r = Adjusted();
  EXPECT_GT(r.rms_before_px, 0.5);
  EXPECT_LT(r.rms_after_px, 0.3);
  EXPECT_GT(r.tracks_used, r.tracks / 2);
  // The 3-sigma threshold on heavy-tailed residuals (shadows and cars move between dates): after the Cauchy solve
  // the inliers' spread is tight (threshold 0.30 px here) and a quarter of the observations go (178 of 709 on
  // this scene); more than a third would leave the sparse images bare.
  EXPECT_LT(r.observations_rejected, (r.observations + r.observations_rejected) / 3);
  EXPECT_GT(r.outlier_threshold_px, 0.2);
  EXPECT_LE(r.outlier_threshold_px, BiasAdjustmentOptions{}.outlier_threshold_px);
  const auto& images = Tile().dataset.images;
  const ImageCorrection& gc = r.corrections.images[std::size_t(r.gauge_image)];
  EXPECT_TRUE(gc.gauge);
  EXPECT_EQ(gc.t, Eigen::Vector2d::Zero());
  const Eigen::Vector3d centre = Tile().frame.LonLatHFromTile(0.5 * (Tile().box.min + Tile().box.max));
  const double gz = images[std::size_t(r.gauge_image)].rpc.IncidenceAt(centre).zenith_deg;
  for (std::size_t i = 0; i < images.size(); ++i) {
    EXPECT_GE(images[i].rpc.IncidenceAt(centre).zenith_deg, gz - 0.1) << images[i].name;
    if (int(i) != r.gauge_image) {
      EXPECT_FALSE(r.corrections.images[i].gauge);
    }
  }
}

// The report's figures follow from its own corrections and points: the (A, t) it reports are the ones solved.
double RmsFromReport(const BiasAdjustmentReport& r) {
  double s = 0;
  int n = 0;
  for (std::size_t k = 0; k < Ties().tracks.size(); ++k) {
    if (!r.points_lon_lat_h[k].allFinite()) continue;
    for (std::size_t j = 0; j < Ties().tracks[k].observations.size(); ++j) {
      if (!r.used[k][j]) continue;
      const Observation& o = Ties().tracks[k].observations[j];
      const Eigen::Vector2d e =
          CorrectedResidual(Tile().dataset.images[std::size_t(o.image)].rpc,
                            r.corrections.images[std::size_t(o.image)], r.points_lon_lat_h[k], o.pixel);
      s += e.squaredNorm();
      ++n;
    }
  }
  return std::sqrt(s / n);
}

TEST(BiasAdjustment, ReportedCorrectionsReproduceTheReportedResidual) {
  EXPECT_NEAR(RmsFromReport(Adjusted()), Adjusted().rms_after_px, 1e-9);
  BiasAdjustmentOptions o;
  o.model = CorrectionModel::kAffine;
  const BiasAdjustmentReport a = AdjustBiases(Tile().dataset.images, Ties().tracks, o);
  EXPECT_EQ(a.corrections.model, CorrectionModel::kAffine);
  EXPECT_LT(a.rms_after_px, 0.3);
  EXPECT_NEAR(RmsFromReport(a), a.rms_after_px, 1e-9);
  bool any_linear = false;
  for (const ImageCorrection& c : a.corrections.images) any_linear |= !c.A.isIdentity();
  EXPECT_TRUE(any_linear);
}

TEST(BiasAdjustment, IsDeterministic) {
  const BiasAdjustmentReport again = AdjustBiases(Tile().dataset.images, Ties().tracks, {});
  for (std::size_t i = 0; i < again.corrections.images.size(); ++i)
    EXPECT_EQ(again.corrections.images[i].t, Adjusted().corrections.images[i].t);
  EXPECT_EQ(again.rms_after_px, Adjusted().rms_after_px);
}

TEST(BiasAdjustment, CostMatchesAHandComputation) {
  const io::SatImage& im = Tile().dataset.images[1];
  const Eigen::Vector3d llh0 = Tile().frame.LonLatHFromTile(Eigen::Vector3d(3, -4, 2));
  // ProjectRpc is RpcModel::Project.
  const Eigen::Vector2d p0 = ProjectRpc(im.rpc, llh0.x(), llh0.y(), llh0.z());
  EXPECT_LT((p0 - im.rpc.Project(llh0)).norm(), 1e-9);

  ReprojectionCost<6> cost;
  cost.rpc = &im.rpc;
  cost.point = PointFrameAt(llh0);
  cost.frame = CorrectionFrameOf(im.width, im.height);
  cost.observed = Eigen::Vector2d(101.5, 87.25);
  const double dp[3] = {1.5, -2.0, 3.0};
  const double corr[6] = {0.5, -0.25, 0.1, 0.2, -0.3, 0.05};
  double res[2];
  ASSERT_TRUE(cost(dp, corr, res));
  // By hand: metres east and north to degrees, the RPC, then t + D (P - centre) / (max(w, h) / 2).
  const double m_lon = 111320.0 * std::cos(llh0.y() * M_PI / 180), m_lat = 111320.0;
  const Eigen::Vector2d P =
      im.rpc.Project(Eigen::Vector3d(llh0.x() + 1.5 / m_lon, llh0.y() - 2.0 / m_lat, llh0.z() + 3));
  const Eigen::Vector2d centre((im.width - 1) / 2.0, (im.height - 1) / 2.0);
  const double s = std::max(im.width, im.height) / 2.0;
  Eigen::Matrix2d D;
  D << 0.1, 0.2, -0.3, 0.05;
  const Eigen::Vector2d expected = P + Eigen::Vector2d(0.5, -0.25) + D * (P - centre) / s - cost.observed;
  EXPECT_NEAR(res[0], expected.x(), 1e-9);
  EXPECT_NEAR(res[1], expected.y(), 1e-9);

  ReprojectionCost<2> tcost{&im.rpc, cost.point, cost.frame, cost.observed};
  ASSERT_TRUE(tcost(dp, corr, res));
  EXPECT_NEAR(res[0], P.x() + 0.5 - cost.observed.x(), 1e-9);
  EXPECT_NEAR(res[1], P.y() - 0.25 - cost.observed.y(), 1e-9);
}

TEST(BiasAdjustment, IntersectionOfExactObservationsReturnsThePoint) {
  const auto& images = Tile().dataset.images;
  std::vector<const geo::RpcModel*> rpcs;
  Track t;
  const Eigen::Vector3d truth = Tile().frame.LonLatHFromTile(Eigen::Vector3d(-7, 11, 4.5));
  for (std::size_t i = 0; i < images.size(); ++i) {
    rpcs.push_back(&images[i].rpc);
    t.observations.push_back({int(i), images[i].rpc.Project(truth)});
  }
  double rms = 1;
  const Eigen::Vector3d x = IntersectTrack(rpcs, t, Tile().frame.origin().z(), nullptr, &rms);
  const Eigen::Vector3d d = Tile().frame.TileFromLonLatH(x) - Tile().frame.TileFromLonLatH(truth);
  EXPECT_LT(d.norm(), 1e-4);
  EXPECT_LT(rms, 1e-6);
}

TEST(ImageCorrections, RoundTripThroughJson) {
  const fs::path dir = testing::FreshDir("biasadj", "json_" + std::to_string(::getpid()));
  ImageCorrections c;
  c.model = CorrectionModel::kAffine;
  ImageCorrection a;
  a.name = "IMG_A";
  a.A << 1.0001, -0.0002, 0.0003, 0.9998;
  a.t = Eigen::Vector2d(1.25, -0.5);
  a.adjusted = true;
  a.observations = 42;
  a.rms_before_px = 1.7;
  a.rms_after_px = 0.12;
  ImageCorrection g;
  g.name = "IMG_G";
  g.gauge = g.adjusted = true;
  c.images = {a, g};
  c.Write(dir / "rpc_corrections.json");
  const ImageCorrections r = ImageCorrections::Read(dir / "rpc_corrections.json");
  EXPECT_EQ(r.model, CorrectionModel::kAffine);
  ASSERT_EQ(r.images.size(), 2u);
  EXPECT_EQ(r.images[0].A, a.A);
  EXPECT_EQ(r.images[0].t, a.t);
  EXPECT_EQ(r.images[0].observations, 42);
  EXPECT_EQ(r.images[0].rms_after_px, 0.12);
  EXPECT_TRUE(r.images[1].gauge);
  ASSERT_NE(r.Find("IMG_G"), nullptr);
  EXPECT_EQ(r.Find("nope"), nullptr);

  WriteTextAtomically(dir / "bad.json", R"({"format": "satsplat-rpc-corrections", "version": 1, "model": "x"})");
  EXPECT_NE(
      testing::FileErrorOf([&] { ImageCorrections::Read(dir / "bad.json"); }).find("unknown correction model"),
      std::string::npos);
  WriteTextAtomically(dir / "other.json", R"({"format": "satsplat-plan", "version": 1})");
  EXPECT_NE(testing::FileErrorOf([&] { ImageCorrections::Read(dir / "other.json"); }).find("other.json"),
            std::string::npos);
  WriteTextAtomically(dir / "trunc.json",
                      R"({"format": "satsplat-rpc-corrections", "version": 1, "model": "trans)");
  EXPECT_NE(
      testing::FileErrorOf([&] { ImageCorrections::Read(dir / "trunc.json"); }).find("bad RPC corrections JSON"),
      std::string::npos);
  fs::remove_all(dir);
}

TEST(ApplyCorrection, ComposesWithTheAffineCameraInFullImageAndWindowPixels) {
  const io::SatImage& im = Tile().dataset.images[2];
  const splat::AffineCamera cam =
      geo::FitAffineCamera(im.rpc, Tile().frame, Tile().box, im.width, im.height).camera;
  ImageCorrection c;
  c.A << 1.001, 0.002, -0.001, 0.999;
  c.t = Eigen::Vector2d(1.5, -0.75);
  const Eigen::Vector2d o(40, 25);  // a window's top-left pixel
  splat::AffineCamera win = cam;
  win.b -= o;
  const splat::AffineCamera full_c = ApplyCorrection(cam, c);
  const splat::AffineCamera win_c = ApplyCorrection(win, c, o);
  Rng rng(9);
  for (int k = 0; k < 10; ++k) {
    const Eigen::Vector3d p(rng.Uniform(-30, 30), rng.Uniform(-30, 30), rng.Uniform(-5, 20));
    const Eigen::Vector2d expected = c.Apply(cam.Project(p));
    EXPECT_LT((full_c.Project(p) - expected).norm(), 1e-9);
    EXPECT_LT((win_c.Project(p) + o - expected).norm(), 1e-9);
  }
  // A translation only moves b.
  ImageCorrection t;
  t.t = Eigen::Vector2d(-2, 3);
  const splat::AffineCamera tc = ApplyCorrection(cam, t);
  EXPECT_EQ(tc.W, cam.W);
  EXPECT_EQ(tc.b, cam.b + t.t);
}

TEST(BiasAdjustment, CorrectedAffineCamerasReprojectTheTiePoints) {
  // The corrected affine cameras of every image bring a track's observations together: each observation lies
  // within a fraction of a pixel of the corrected camera's projection of the adjusted point.
  const BiasAdjustmentReport& r = Adjusted();
  const auto& images = Tile().dataset.images;
  std::vector<splat::AffineCamera> cams;
  for (std::size_t i = 0; i < images.size(); ++i) {
    const splat::AffineCamera cam =
        geo::FitAffineCamera(images[i].rpc, Tile().frame, Tile().box, images[i].width, images[i].height).camera;
    cams.push_back(ApplyCorrection(cam, r.corrections.images[i]));
  }
  std::vector<double> e;
  for (std::size_t k = 0; k < Ties().tracks.size(); ++k) {
    if (!r.points_lon_lat_h[k].allFinite()) continue;
    const Eigen::Vector3d p = Tile().frame.TileFromLonLatH(r.points_lon_lat_h[k]);
    for (const Observation& o : Ties().tracks[k].observations)
      e.push_back((cams[std::size_t(o.image)].Project(p) - o.pixel).norm());
  }
  std::sort(e.begin(), e.end());
  EXPECT_LT(e[e.size() / 2], 0.3);
}

TEST(BiasAdjustment, BadInputsFail) {
  const std::vector<io::SatImage> one{Tile().dataset.images[0]};
  EXPECT_THROW(AdjustBiases(one, Ties().tracks, {}), Error);
  EXPECT_THROW(AdjustBiases(Tile().dataset.images, {}, {}), Error);
  BiasAdjustmentOptions o;
  o.outlier_threshold_px = 0;
  try {
    o.Check();
    ADD_FAILURE() << "no error";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "outlier_threshold_px");
  }
  BiasAdjustmentOptions r;
  r.refine_loss_scale_px = -0.3;
  try {
    r.Check();
    ADD_FAILURE() << "no error";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "refine_loss_scale_px");
  }
}

// The second, Cauchy solve is what brings this scene's worst image within the bound: without it (Huber at 1 px,
// rejection, final solve) the worst image is further off.
TEST(BiasAdjustment, TheCauchySolveLowersTheWorstRecoveryError) {
  BiasAdjustmentOptions huber_only;
  huber_only.refine_loss_scale_px = 0;
  const BiasAdjustmentReport plain = AdjustBiases(Tile().dataset.images, Ties().tracks, huber_only);
  auto worst = [](const BiasAdjustmentReport& r) {
    std::vector<Eigen::Vector2d> t;
    for (const ImageCorrection& c : r.corrections.images) t.push_back(c.t);
    const std::vector<double> e = RecoveryErrors(t);
    return *std::max_element(e.begin(), e.end());
  };
  const double with_cauchy = worst(Adjusted()), without = worst(plain);
  spdlog::info("worst recovery error: {:.4f} px with the Cauchy solve, {:.4f} px without", with_cauchy, without);
  EXPECT_LT(with_cauchy, kWorstRecoveryErrorPx);
  EXPECT_GT(without, kWorstRecoveryErrorPx);
}

}  // namespace
}  // namespace satsplat::photogrammetry
