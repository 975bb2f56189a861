#include "optim/multiscale.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <set>
#include <utility>

#include "optim/losses.h"
#include "test_main.h"
#include "util/rng.h"

namespace satsplat::optim {
namespace {

constexpr double kHalfExtentM = 40.0;
constexpr double kAltitudeM = 12.5;
constexpr double kGsdM = 0.5;

TEST(Multiscale, NovelCamerasAreReproduciblePerSeed) {
  const MultiscaleOptions m;
  Rng a(11), b(11), c(12);
  bool differs = false;
  for (int k = 0; k < 20; ++k) {
    const splat::AffineCamera ca = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, kGsdM, &a);
    const splat::AffineCamera cb = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, kGsdM, &b);
    const splat::AffineCamera cc = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, kGsdM, &c);
    EXPECT_TRUE(ca.W == cb.W && ca.b == cb.b) << k;
    differs = differs || !(ca.W == cc.W);
  }
  EXPECT_TRUE(differs);
  EXPECT_EQ(a.State(), b.State());
}

// The draws' order is part of every run's reproducible sequence (checkpoints, benchmarks): pinned here.
TEST(Multiscale, NovelCamerasDrawInTheDocumentedOrder) {
  const MultiscaleOptions m;
  for (std::uint64_t seed : {21u, 22u, 23u}) {
    Rng a(seed), b(seed);
    const splat::AffineCamera cam = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, kGsdM, &a);
    const double grid[3] = {-m.target_grid, 0.0, m.target_grid};
    const double y = grid[b.Integer(0, 2)] * 2 * kHalfExtentM;
    const double x = grid[b.Integer(0, 2)] * 2 * kHalfExtentM;
    const double zoom = b.Uniform(m.zoom_min, m.zoom_max);
    const double elevation_deg = b.Uniform(m.elevation_min_deg, m.elevation_max_deg);
    const double azimuth_deg = b.Uniform(0, 360);
    const splat::AffineCamera expected =
        geo::NovelCamera(Eigen::Vector3d(x, y, kAltitudeM), azimuth_deg, elevation_deg, zoom, 1.0 / kGsdM,
                         m.image_size, m.image_size);
    EXPECT_TRUE(cam.W == expected.W && cam.b == expected.b) << seed;
    EXPECT_EQ(a.State(), b.State());
  }
}

// Every camera looks at a grid target from the sampled ranges: the target projects to the image centre, the
// rows of W are the zoom times the scene scale long, the viewing direction's elevation is in range.
TEST(Multiscale, NovelCamerasFollowThePapersSampler) {
  MultiscaleOptions m;
  m.image_size = 40;
  Rng rng(5);
  std::set<std::pair<int, int>> cells;
  const double cell = m.target_grid * 2 * kHalfExtentM;
  for (int k = 0; k < 300; ++k) {
    const splat::AffineCamera cam = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, kGsdM, &rng);
    ASSERT_EQ(cam.width, m.image_size);
    ASSERT_EQ(cam.height, m.image_size);
    const Eigen::Vector2d centre = Eigen::Vector2d::Constant((m.image_size - 1) / 2.0);
    const Eigen::Vector2d xy = cam.W.leftCols<2>().inverse() * (centre - cam.b - cam.W.col(2) * kAltitudeM);
    const double ix = xy.x() / cell, iy = xy.y() / cell;
    EXPECT_NEAR(ix, std::round(ix), 1e-6) << k;
    EXPECT_NEAR(iy, std::round(iy), 1e-6) << k;
    EXPECT_LE(std::abs(std::round(ix)), 1.0);
    EXPECT_LE(std::abs(std::round(iy)), 1.0);
    cells.insert({int(std::round(ix)), int(std::round(iy))});
    const double zoom = cam.W.row(0).norm() * kGsdM;
    EXPECT_NEAR(cam.W.row(1).norm() * kGsdM, zoom, 1e-9);
    EXPECT_GE(zoom, m.zoom_min - 1e-9);
    EXPECT_LE(zoom, m.zoom_max + 1e-9);
    const Eigen::Vector3d f = Eigen::Vector3d(cam.W.row(1)).cross(Eigen::Vector3d(cam.W.row(0))).normalized();
    const double elevation_deg = std::asin(f.z()) * 180 / M_PI;
    EXPECT_GE(elevation_deg, m.elevation_min_deg - 1e-6);
    EXPECT_LE(elevation_deg, m.elevation_max_deg + 1e-6);
  }
  EXPECT_EQ(cells.size(), 9u);  // all of the 3 x 3 targets
}

TEST(Multiscale, RefinementNeedsMultiscaleAndAWeight) {
  OptimiseOptions o;
  EXPECT_TRUE(RefinementEnabled(o));
  o.multiscale = false;
  EXPECT_FALSE(RefinementEnabled(o));
  o.multiscale = true;
  o.weights.refine_norm = o.weights.refine_dist = o.weights.refine_ent = 0;
  EXPECT_FALSE(RefinementEnabled(o));
  o.weights.refine_dist = 0.1;
  EXPECT_TRUE(RefinementEnabled(o));
}

TEST(Multiscale, RefineLossOfOnlyTheEntropyIsTheWeightedOpacityEntropy) {
  splat::Surfels<float> s(3, 3);
  s.SetZero();
  s.quats.col(0).setOnes();
  s.opacity_logits << -1.0f, 0.5f, 2.0f;
  OptimiseOptions o;
  o.weights.refine_norm = o.weights.refine_dist = 0;
  o.weights.refine_ent = 0.3;
  splat::AffineCamera cam;
  cam.W << 1, 0, 0, 0, -1, 0;
  cam.b << 8, 8;
  cam.width = cam.height = 16;
  splat::Surfels<float> g(3, 3);
  g.SetZero();
  g.opacity_logits.setConstant(1.0f);  // the gradient is added to what is there
  Eigen::VectorXf ge;
  const double expected = 0.3 * OpacityEntropyLoss<float>(s.opacity_logits, &ge);
  EXPECT_DOUBLE_EQ(RefineLoss(s, cam, o, 1.0, &g), expected);
  for (int i = 0; i < 3; ++i) EXPECT_FLOAT_EQ(g.opacity_logits(i), 1.0f + 0.3f * ge(i));
  EXPECT_TRUE(g.means_in_tile.isZero());
}

}  // namespace
}  // namespace satsplat::optim
