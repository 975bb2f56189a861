#include "splat/rasterizer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>

#include "splat/test_scenes.h"
#include "test_main.h"

namespace satsplat::splat {
namespace {

using testing::EdgeOnQuat;
using testing::HardScene;
using testing::PointAtPixel;
using testing::RandomScene;
using testing::RelMaxError;
using testing::SceneOptions;
using testing::TestCamera;

RenderOptions AllOutputs(DepthMeasure measure = DepthMeasure::kViewDepth) {
  RenderOptions o;
  o.features = o.depth = o.alpha = o.normal = o.distortion = o.median = true;
  o.depth_measure = measure;
  return o;
}

// Compares every requested output of a tiled render with the dense reference.
template <typename T>
void ExpectParity(const RenderOutputs<T>& tiled, const RenderOutputs<double>& dense, double tol) {
  EXPECT_LT(RelMaxError(tiled.features.data, dense.features.data), tol) << "features";
  EXPECT_LT(RelMaxError(tiled.depth.data, dense.depth.data), tol) << "depth";
  EXPECT_LT(RelMaxError(tiled.alpha.data, dense.alpha.data), tol) << "alpha";
  EXPECT_LT(RelMaxError(tiled.normal.data, dense.normal.data), tol) << "normal";
  EXPECT_LT(RelMaxError(tiled.distortion.data, dense.distortion.data), tol) << "distortion";
  EXPECT_LT(RelMaxError(tiled.median.data, dense.median.data), tol) << "median";
}

TEST(RasterizerParity, TiledFloatMatchesDenseOnRandomScenes) {
  // 45 x 37: not a multiple of 16, so the border tiles are partial.
  const AffineCamera cam = TestCamera(45, 37);
  for (int trial = 0; trial < 3; ++trial) {
    const Surfels<double> s = RandomScene(cam, SceneOptions{}, satsplat::testing::TestSeed() + trial);
    for (DepthMeasure m : {DepthMeasure::kViewDepth, DepthMeasure::kAltitude}) {
      const RenderOutputs<double> dense = RenderDense(s, cam, AllOutputs(m));
      const RenderOutputs<float> tiled = Render(s.Cast<float>(), cam, AllOutputs(m));
      ExpectParity(tiled, dense, 1e-5);
    }
  }
}

TEST(RasterizerParity, TiledMatchesDenseOnHardCases) {
  const AffineCamera cam = TestCamera(50, 34);
  const Surfels<double> s = HardScene(cam, satsplat::testing::TestSeed());
  const RenderOutputs<double> dense = RenderDense(s, cam, AllOutputs());
  const RenderOutputs<double> tiled_d = Render(s, cam, AllOutputs());
  ExpectParity(tiled_d, dense, 1e-12);
  const RenderOutputs<float> tiled_f = Render(s.Cast<float>(), cam, AllOutputs());
  ExpectParity(tiled_f, dense, 1e-5);
  // The portable (SSE2) kernels as well as the AVX2 ones the CPU may pick.
  RenderOptions baseline = AllOutputs();
  baseline.kernels = RenderOptions::Kernels::kBaseline;
  ExpectParity(Render(s.Cast<float>(), cam, baseline), dense, 1e-5);
  ExpectParity(Render(s, cam, baseline), dense, 1e-12);
  // The empty right part (the last tile column included) renders nothing; the deep stack saturates alpha.
  for (int row = 0; row < cam.height; ++row)
    for (int col = 44; col < cam.width; ++col) EXPECT_EQ(tiled_f.alpha.at(0, row, col), 0.0f);
  EXPECT_GT(dense.alpha.at(0, 14, 13), 0.99);
}

// Surfels whose centres lie outside the image, up to beyond the farthest reach of their footprint, with the
// whole range of scales, orientations and opacities: the tiled renderer skips the projection of those that
// cannot reach the image; the dense reference projects every one. Every pixel agrees, including the surfels
// just inside the culling bound.
TEST(RasterizerParity, SurfelsOutsideTheImageCulledOnlyWhereTheyCannotReachIt) {
  const AffineCamera cam = TestCamera(40, 30);
  std::mt19937_64 rng(satsplat::testing::TestSeed() ^ 0xc011);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const int n = 600;
  Surfels<double> s(n, 3);
  for (int i = 0; i < n; ++i) {
    // A centre 0-40 px outside one of the four borders.
    const double out = 40.0 * uni(rng), along = uni(rng);
    double col = 0, row = 0;
    switch (i % 4) {
      case 0:
        col = -out, row = along * cam.height;
        break;
      case 1:
        col = cam.width - 1 + out, row = along * cam.height;
        break;
      case 2:
        col = along * cam.width, row = -out;
        break;
      default:
        col = along * cam.width, row = cam.height - 1 + out;
        break;
    }
    s.means_in_tile.row(i) = PointAtPixel(cam, col, row, 10.0 * uni(rng)).transpose();
    s.quats.row(i) << uni(rng) - 0.5, uni(rng) - 0.5, uni(rng) - 0.5, uni(rng) - 0.5;
    s.log_scales(i, 0) = -1.0 + 3.5 * uni(rng);  // 0.37 .. 12 m, up to the bound's reach
    s.log_scales(i, 1) = -1.0 + 3.5 * uni(rng);
    s.opacity_logits[i] = -2.0 + 10.0 * uni(rng);  // up to opacity 0.9997: the largest cut radius
    s.features.row(i) << uni(rng), uni(rng), uni(rng);
  }
  RenderOptions o;
  o.features = o.alpha = o.depth = true;
  const RenderOutputs<double> dense = RenderDense(s, cam, o);
  const RenderOutputs<double> tiled = Render(s, cam, o);
  EXPECT_LT(RelMaxError(tiled.alpha.data, dense.alpha.data), 1e-12);
  EXPECT_LT(RelMaxError(tiled.features.data, dense.features.data), 1e-12);
  double covered = 0;
  for (double a : dense.alpha.data) covered += a > 0.01 ? 1 : 0;
  EXPECT_GT(covered, 0.2 * cam.width * cam.height);  // the outside surfels do reach into the image
}

// The depth order's radix sort on keys of both signs with many exact ties: 2,400 surfels sharing 40 centres (60
// each, so their depths tie and their index decides), altitudes -30..30 m. Every output agrees with the dense
// reference, whose order is an explicit (depth, index) comparison.
TEST(RasterizerParity, TiedAndSignedDepthsBlendInTheReferenceOrder) {
  const AffineCamera cam = TestCamera(36, 28);
  std::mt19937_64 rng(satsplat::testing::TestSeed() ^ 0x71e5);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const int centres = 40, per_centre = 60, n = centres * per_centre;
  std::vector<Eigen::Vector3d> c(centres);
  for (auto& p : c) p = PointAtPixel(cam, 36.0 * uni(rng), 28.0 * uni(rng), -30.0 + 60.0 * uni(rng));
  Surfels<double> s(n, 3);
  for (int i = 0; i < n; ++i) {
    s.means_in_tile.row(i) = c[std::size_t(i % centres)].transpose();  // interleaved: ties far apart in index
    s.quats.row(i) << uni(rng) - 0.5, uni(rng) - 0.5, uni(rng) - 0.5, uni(rng) - 0.5;
    s.log_scales(i, 0) = 0.2 + 1.2 * uni(rng);
    s.log_scales(i, 1) = 0.2 + 1.2 * uni(rng);
    s.opacity_logits[i] = -3.0 + 2.0 * uni(rng);  // faint, so that many layers blend before the early stop
    for (int k = 0; k < 3; ++k) s.features(i, k) = uni(rng);
  }
  for (DepthMeasure m : {DepthMeasure::kViewDepth, DepthMeasure::kAltitude}) {
    const RenderOutputs<double> dense = RenderDense(s, cam, AllOutputs(m));
    ExpectParity(Render(s, cam, AllOutputs(m)), dense, 1e-12);
    ExpectParity(Render(s.Cast<float>(), cam, AllOutputs(m)), dense, 5e-5);  // float sums over ~60 layers
  }
}

TEST(RasterizerParity, EmptySceneRendersZero) {
  const AffineCamera cam = TestCamera(20, 17);
  const Surfels<float> s(0, 3);
  const RenderOutputs<float> out = Render(s, cam, AllOutputs());
  for (float v : out.alpha.data) EXPECT_EQ(v, 0.0f);
  for (float v : out.features.data) EXPECT_EQ(v, 0.0f);
}

// An opaque square surfel facing a nadir camera covers the pixels of its area.
TEST(RasterizerGeometry, OpaqueSquareCoversExpectedArea) {
  AffineCamera cam;
  cam.W << 2.0, 0.0, 0.0, 0.0, -2.0, 0.0;  // 0.5 m per pixel, nadir
  cam.b = Eigen::Vector2d(32.0, 32.0);
  cam.width = cam.height = 64;
  // A wide flat Gaussian: with sigma = 4 m = 8 px and opacity ~1, alpha >= 0.5 where G >= 0.5,
  // i.e. u^2 + v^2 <= 2 ln 2: a disc of radius 8 sqrt(2 ln 2) px.
  Surfels<double> s(1, 1);
  s.means_in_tile.row(0) << 0.0, 0.0, 5.0;
  s.quats.row(0) << 1.0, 0.0, 0.0, 0.0;
  s.log_scales.row(0) << std::log(4.0), std::log(4.0);
  s.opacity_logits[0] = 12.0;
  s.features(0, 0) = 1.0;
  RenderOptions o;
  o.alpha = true;
  const RenderOutputs<float> out = Render(s.Cast<float>(), cam, o);
  int covered = 0;
  for (float a : out.alpha.data) covered += a >= 0.5f ? 1 : 0;
  const double expected = M_PI * 64.0 * 2.0 * std::log(2.0);
  EXPECT_NEAR(covered, expected, 0.05 * expected);
  // Anisotropic: s_u = 4 m, s_v = 1 m gives an ellipse of 4x smaller area.
  s.log_scales(0, 1) = std::log(1.0);
  const RenderOutputs<float> out2 = Render(s.Cast<float>(), cam, o);
  int covered2 = 0;
  for (float a : out2.alpha.data) covered2 += a >= 0.5f ? 1 : 0;
  EXPECT_NEAR(covered2, expected / 4.0, 0.08 * expected / 4.0);
}

TEST(RasterizerGeometry, EdgeOnSurfelCoversAlmostNothingAndHasFiniteGradients) {
  const AffineCamera cam = TestCamera(32, 32);
  Surfels<double> s(1, 3);
  s.means_in_tile.row(0) = PointAtPixel(cam, 16.2, 15.7, 3.0).transpose();
  s.quats.row(0) = EdgeOnQuat(cam, 0.4).transpose();
  s.log_scales.row(0) << std::log(6.0), std::log(6.0);
  s.opacity_logits[0] = 8.0;
  s.features.row(0) << 0.2, 0.5, 0.9;
  RenderOptions o = AllOutputs();
  RenderState<double> st;
  const RenderOutputs<double> out = Render(s, cam, o, &st);
  int touched = 0;
  for (double a : out.alpha.data) touched += a > 0.01 ? 1 : 0;
  // A face-on surfel of this size would cover hundreds of pixels; edge-on only the low-pass footprint remains.
  // The low-pass footprint with o ~ 1: exp(-|x - x0|^2 / (2 sigma^2)) > 0.01 within 2.15 px, about 14.5 px.
  EXPECT_LE(touched, 16);
  EXPECT_GE(touched, 1);
  Surfels<double> face_on = s;
  face_on.quats.row(0) << 1.0, 0.0, 0.0, 0.0;
  int face_on_touched = 0;
  for (double a : Render(face_on, cam, o).alpha.data) face_on_touched += a > 0.01 ? 1 : 0;
  EXPECT_GT(face_on_touched, 500);
  OutputGrads<double> og;
  og.features = Image<double>(3, 32, 32, 1.0);
  og.depth = Image<double>(1, 32, 32, 1.0);
  og.alpha = Image<double>(1, 32, 32, 1.0);
  og.normal = Image<double>(3, 32, 32, 1.0);
  og.distortion = Image<double>(1, 32, 32, 1.0);
  og.median = Image<double>(1, 32, 32, 1.0);
  RenderGrads<double> g;
  RenderBackward(s, cam, o, st, og, &g);
  EXPECT_TRUE(g.surfels.means_in_tile.allFinite());
  EXPECT_TRUE(g.surfels.quats.allFinite());
  EXPECT_TRUE(g.surfels.log_scales.allFinite());
  EXPECT_TRUE(g.surfels.opacity_logits.allFinite());
  EXPECT_TRUE(g.b.allFinite());
  EXPECT_GT(g.surfels.opacity_logits.cwiseAbs().sum(), 0.0);
}

TEST(RasterizerBackward, DeterministicModeIsReproducibleAndMatchesAtomicMode) {
  const AffineCamera cam = TestCamera(40, 40);
  SceneOptions so;
  so.count = 300;
  const Surfels<float> s = RandomScene(cam, so, satsplat::testing::TestSeed()).Cast<float>();
  RenderOptions o = AllOutputs();
  RenderState<float> st;
  const RenderOutputs<float> out = Render(s, cam, o, &st);
  OutputGrads<float> og;
  og.features = out.features;
  og.depth = out.depth;
  RenderGrads<float> g1, g2, g3;
  RenderBackward(s, cam, o, st, og, &g1);
  RenderBackward(s, cam, o, st, og, &g2);
  EXPECT_EQ(g1.surfels.means_in_tile, g2.surfels.means_in_tile);
  EXPECT_EQ(g1.surfels.quats, g2.surfels.quats);
  EXPECT_EQ(g1.surfels.features, g2.surfels.features);
  EXPECT_EQ(g1.b, g2.b);
  o.deterministic = false;
  RenderBackward(s, cam, o, st, og, &g3);
  EXPECT_TRUE(g1.surfels.means_in_tile.isApprox(g3.surfels.means_in_tile, 1e-4f));
  EXPECT_TRUE(g1.surfels.features.isApprox(g3.surfels.features, 1e-4f));
  // The portable kernels agree with the dispatched ones.
  RenderOptions ob = AllOutputs();
  ob.kernels = RenderOptions::Kernels::kBaseline;
  RenderState<float> stb;
  Render(s, cam, ob, &stb);
  RenderGrads<float> g4;
  RenderBackward(s, cam, ob, stb, og, &g4);
  EXPECT_TRUE(g1.surfels.means_in_tile.isApprox(g4.surfels.means_in_tile, 1e-4f));
  EXPECT_TRUE(g1.surfels.quats.isApprox(g4.surfels.quats, 1e-4f));
  EXPECT_TRUE(g1.surfels.features.isApprox(g4.surfels.features, 1e-4f));
}

TEST(RasterizerBackward, DensifyStatsAccumulate) {
  const AffineCamera cam = TestCamera(32, 32);
  Surfels<double> s = RandomScene(cam, SceneOptions{}, satsplat::testing::TestSeed());
  s.means_in_tile.row(0) << 1e4, 1e4, 0.0;  // far outside: never visible
  RenderOptions o;
  RenderState<double> st;
  const RenderOutputs<double> out = Render(s, cam, o, &st);
  OutputGrads<double> og;
  og.features = out.features;
  DensifyStats stats;
  stats.Reset(s.size());
  RenderGrads<double> g;
  RenderBackward(s, cam, o, st, og, &g, &stats);
  RenderBackward(s, cam, o, st, og, &g, &stats);
  EXPECT_EQ(stats.visible_count[0], 0);
  EXPECT_EQ(stats.grad2d_norm_sum[0], 0.0);
  int visible = 0, with_grad = 0;
  for (int i = 1; i < s.size(); ++i) {
    if (stats.visible_count[i] > 0) {
      ++visible;
      EXPECT_EQ(stats.visible_count[i], 2);
      with_grad += stats.grad2d_norm_sum[i] > 0.0 ? 1 : 0;
    }
  }
  EXPECT_GT(with_grad, visible / 2);
  EXPECT_GT(visible, s.size() / 2);
}

TEST(RasterizerInputs, RejectsBadInputs) {
  const AffineCamera cam = TestCamera(16, 16);
  Surfels<float> s(3, 2);
  s.SetZero();
  s.quats.col(0).setOnes();
  s.opacity_logits.resize(2);
  EXPECT_THROW(Render(s, cam, RenderOptions{}), std::invalid_argument);
  Surfels<float> ok(1, 2);
  ok.SetZero();
  ok.quats(0, 0) = 1;
  AffineCamera bad = cam;
  bad.width = 0;
  EXPECT_THROW(Render(ok, bad, RenderOptions{}), std::invalid_argument);
  bad = cam;
  bad.W.row(1) = bad.W.row(0);
  EXPECT_THROW(Render(ok, bad, RenderOptions{}), std::invalid_argument);
  ok.means_in_tile(0, 0) = std::nanf("");
  EXPECT_THROW(Render(ok, cam, RenderOptions{}), std::invalid_argument);
}

// The dispatched float kernels (on an AVX2 CPU, explicit 8-lane spans) against the portable ones (the scalar
// span loops, the reference): every output of the forward and every gradient block of the backward, for the
// albedo channel count, a generic one and no features, with and without the extra outputs, on the random and the
// hard scenes. On a CPU without AVX2 both are the portable kernels and the comparison is trivially equal.
void ExpectGradsClose(const RenderGrads<float>& a, const RenderGrads<float>& b, const std::string& what) {
  const auto close = [](const auto& x, const auto& y) {
    const double scale = std::max(1e-6, static_cast<double>(y.cwiseAbs().maxCoeff()));
    return static_cast<double>((x - y).cwiseAbs().maxCoeff()) / scale;
  };
  EXPECT_LT(close(a.surfels.means_in_tile, b.surfels.means_in_tile), 2e-4) << what << " means";
  EXPECT_LT(close(a.surfels.quats, b.surfels.quats), 2e-4) << what << " quats";
  EXPECT_LT(close(a.surfels.log_scales, b.surfels.log_scales), 2e-4) << what << " scales";
  EXPECT_LT(close(a.surfels.opacity_logits, b.surfels.opacity_logits), 2e-4) << what << " opacities";
  if (b.surfels.features.size() > 0 && b.surfels.features.cwiseAbs().maxCoeff() > 0.0f) {
    EXPECT_LT(close(a.surfels.features, b.surfels.features), 2e-4) << what << " features";
  }
  EXPECT_LT((a.b - b.b).cwiseAbs().maxCoeff() / std::max(1e-6, b.b.cwiseAbs().maxCoeff()), 2e-4) << what << " b";
}

// A render without features gathers none, so a backward with a feature gradient after it is refused, naming
// the problem (it would read features that were never gathered).
TEST(RasterizerBackward, AFeatureGradientAfterARenderWithoutFeaturesIsRefused) {
  const AffineCamera cam = TestCamera(24, 20);
  const Surfels<float> s = RandomScene(cam, SceneOptions{}, satsplat::testing::TestSeed()).Cast<float>();
  RenderOptions o;
  o.features = false;
  o.depth = o.alpha = true;
  RenderState<float> st;
  const RenderOutputs<float> out = Render(s, cam, o, &st);
  OutputGrads<float> og;
  og.depth = out.depth;
  og.features = Image<float>(s.channels(), cam.height, cam.width, 1.0f);
  RenderGrads<float> g;
  try {
    RenderBackward(s, cam, o, st, og, &g);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("feature gradient without a features forward"), std::string::npos)
        << e.what();
  }
  og.features = Image<float>();
  EXPECT_NO_THROW(RenderBackward(s, cam, o, st, og, &g));
}

TEST(RasterizerVectorKernels, MatchTheScalarKernelsOnEveryOutputAndGradient) {
  const AffineCamera cam = TestCamera(53, 45);  // partial border tiles in both directions
  for (const int channels : {3, 4}) {
    for (const bool features : {true, false}) {
      for (const bool extras : {true, false}) {
        SceneOptions so;
        so.count = 400;
        so.channels = channels;
        const Surfels<float> s = RandomScene(cam, so, satsplat::testing::TestSeed() + channels).Cast<float>();
        RenderOptions o;
        o.features = features;
        o.depth = o.alpha = true;
        o.normal = o.distortion = o.median = extras;
        o.depth_measure = DepthMeasure::kAltitude;
        RenderOptions ob = o;
        ob.kernels = RenderOptions::Kernels::kBaseline;
        RenderState<float> st, stb;
        const RenderOutputs<float> out = Render(s, cam, o, &st);
        const RenderOutputs<float> ref = Render(s, cam, ob, &stb);
        const std::string what = std::to_string(channels) + " channels, features " + std::to_string(features) +
                                 ", extras " + std::to_string(extras);
        EXPECT_LT(RelMaxError(out.features.data, ref.features.data), 1e-5) << what;
        EXPECT_LT(RelMaxError(out.depth.data, ref.depth.data), 1e-5) << what;
        EXPECT_LT(RelMaxError(out.alpha.data, ref.alpha.data), 1e-5) << what;
        EXPECT_LT(RelMaxError(out.normal.data, ref.normal.data), 1e-5) << what;
        EXPECT_LT(RelMaxError(out.distortion.data, ref.distortion.data), 1e-4) << what;
        EXPECT_LT(RelMaxError(out.median.data, ref.median.data), 1e-5) << what;
        // Random output gradients on every output the render has.
        std::mt19937_64 rng(satsplat::testing::TestSeed() ^ static_cast<std::uint64_t>(channels * 4 + extras));
        std::uniform_real_distribution<float> uni(-1.0f, 1.0f);
        const auto random_like = [&](int c) {
          Image<float> img(c, cam.height, cam.width);
          for (float& v : img.data) v = uni(rng);
          return img;
        };
        OutputGrads<float> og;
        if (features) og.features = random_like(channels);
        og.depth = random_like(1);
        og.alpha = random_like(1);
        if (extras) {
          og.normal = random_like(3);
          og.distortion = random_like(1);
          og.median = random_like(1);
        }
        RenderGrads<float> g, gb;
        RenderBackward(s, cam, o, st, og, &g);
        RenderBackward(s, cam, ob, stb, og, &gb);
        ExpectGradsClose(g, gb, what);
        EXPECT_GT(gb.surfels.means_in_tile.cwiseAbs().sum(), 0.0f) << what;
      }
    }
  }
  // The hard scene: edge-on surfels, a deep stack that reaches the early stop, surfels across the borders.
  const AffineCamera hard_cam = TestCamera(50, 34);
  const Surfels<float> hard = HardScene(hard_cam, satsplat::testing::TestSeed()).Cast<float>();
  RenderOptions o = AllOutputs();
  RenderOptions ob = o;
  ob.kernels = RenderOptions::Kernels::kBaseline;
  RenderState<float> st, stb;
  const RenderOutputs<float> out = Render(hard, hard_cam, o, &st);
  const RenderOutputs<float> ref = Render(hard, hard_cam, ob, &stb);
  EXPECT_LT(RelMaxError(out.features.data, ref.features.data), 1e-5);
  EXPECT_LT(RelMaxError(out.alpha.data, ref.alpha.data), 1e-5);
  EXPECT_EQ(st.n_contrib, stb.n_contrib);
  OutputGrads<float> og;
  og.features = out.features;
  og.depth = out.depth;
  og.alpha = out.alpha;
  og.normal = out.normal;
  RenderGrads<float> g, gb;
  RenderBackward(hard, hard_cam, o, st, og, &g);
  RenderBackward(hard, hard_cam, ob, stb, og, &gb);
  ExpectGradsClose(g, gb, "hard scene");
}

}  // namespace
}  // namespace satsplat::splat
