#include "optim/multiscale.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <set>
#include <utility>
#include <vector>

#include "optim/adam.h"
#include "optim/geometry_terms.h"
#include "optim/losses.h"
#include "test_main.h"
#include "util/rng.h"

namespace satsplat::optim {
namespace {

constexpr double kHalfExtentM = 40.0;
constexpr double kAltitudeM = 12.5;

TEST(Multiscale, NovelCamerasAreReproduciblePerSeed) {
  const MultiscaleOptions m;
  Rng a(11), b(11), c(12);
  bool differs = false;
  for (int k = 0; k < 20; ++k) {
    const splat::AffineCamera ca = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, &a);
    const splat::AffineCamera cb = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, &b);
    const splat::AffineCamera cc = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, &c);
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
    const splat::AffineCamera cam = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, &a);
    const double grid[3] = {-m.target_grid, 0.0, m.target_grid};
    const double y = grid[b.Integer(0, 2)] * kHalfExtentM;
    const double x = grid[b.Integer(0, 2)] * kHalfExtentM;
    const double zoom = b.Uniform(m.zoom_min, m.zoom_max);
    const double elevation_deg = b.Uniform(m.elevation_min_deg, m.elevation_max_deg);
    const double azimuth_deg = b.Uniform(0, 360);
    const splat::AffineCamera expected =
        geo::NovelCamera(Eigen::Vector3d(x, y, kAltitudeM), azimuth_deg, elevation_deg, zoom,
                         m.image_size / (2 * kHalfExtentM), m.image_size, m.image_size);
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
  const double cell = m.target_grid * kHalfExtentM;        // the paper's 0.25 in NDC of the tile
  const double sigma = m.image_size / (2 * kHalfExtentM);  // the tile fills the image at zoom 1
  for (int k = 0; k < 300; ++k) {
    const splat::AffineCamera cam = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, &rng);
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
    const double zoom = cam.W.row(0).norm() / sigma;
    EXPECT_NEAR(cam.W.row(1).norm() / sigma, zoom, 1e-9);
    EXPECT_GE(zoom, m.zoom_min - 1e-9);
    EXPECT_LE(zoom, m.zoom_max + 1e-9);
    const Eigen::Vector3d f = Eigen::Vector3d(cam.W.row(1)).cross(Eigen::Vector3d(cam.W.row(0))).normalized();
    const double elevation_deg = std::asin(f.z()) * 180 / M_PI;
    EXPECT_GE(elevation_deg, m.elevation_min_deg - 1e-6);
    EXPECT_LE(elevation_deg, m.elevation_max_deg + 1e-6);
  }
  EXPECT_EQ(cells.size(), 9u);  // all of the 3 x 3 targets
}

// The paper's zoom is relative to the scene scale at which the scene (the tile) fills the view: every view's
// ground footprint (on the target's altitude) is 1 / (s^2 sin(elevation)) of the tile's area, whatever the image
// size, and nearly nadir it is a square of side 2 h / s.
TEST(Multiscale, NovelViewFootprintIsTheTileOverTheZoom) {
  for (int size : {40, 96, 256}) {
    MultiscaleOptions m;
    m.image_size = size;
    Rng rng(9);
    const double sigma = m.image_size / (2 * kHalfExtentM);
    for (int k = 0; k < 100; ++k) {
      const splat::AffineCamera cam = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, &rng);
      const double zoom = cam.W.row(0).norm() / sigma;
      const Eigen::Vector3d f = Eigen::Vector3d(cam.W.row(1)).cross(Eigen::Vector3d(cam.W.row(0))).normalized();
      const double footprint_m2 = double(size) * size / std::abs(cam.W.leftCols<2>().determinant());
      const double tile_m2 = 4 * kHalfExtentM * kHalfExtentM;
      EXPECT_NEAR(footprint_m2 / tile_m2, 1.0 / (zoom * zoom * f.z()), 1e-9) << size << " " << k;
      EXPECT_GE(footprint_m2 / tile_m2, 1.0 / (m.zoom_max * m.zoom_max) - 1e-9);
    }
  }
}

// Over many samples the views' ground footprints together cover (nearly) the whole tile: the 3 x 3 targets at
// +-0.25 h with nadir squares of side 2 h / s reach +-0.5 h, the oblique views stretch along their azimuth to
// the borders. (With the zoom relative to the source GSD and 96 px, a footprint was ~10 m on an 80 m tile and
// the targets at +-0.5 h: most of the tile never received L_refine.)
TEST(Multiscale, NovelViewsTogetherCoverTheTile) {
  const MultiscaleOptions m;
  Rng rng(3);
  constexpr int kCells = 40;  // a 40 x 40 grid of ground points over the tile
  std::vector<int> hits(std::size_t(kCells) * kCells, 0);
  constexpr int kSamples = 4000;
  for (int k = 0; k < kSamples; ++k) {
    const splat::AffineCamera cam = SampleNovelCamera(m, kHalfExtentM, kAltitudeM, &rng);
    for (int j = 0; j < kCells; ++j)
      for (int i = 0; i < kCells; ++i) {
        const Eigen::Vector3d p(((i + 0.5) / kCells * 2 - 1) * kHalfExtentM,
                                ((j + 0.5) / kCells * 2 - 1) * kHalfExtentM, kAltitudeM);
        const Eigen::Vector2d px = cam.W * p + cam.b;
        if (px.x() >= -0.5 && px.x() < cam.width - 0.5 && px.y() >= -0.5 && px.y() < cam.height - 0.5)
          ++hits[std::size_t(j) * kCells + i];
      }
  }
  int covered = 0, centre_covered = 0, centre = 0;
  for (int j = 0; j < kCells; ++j)
    for (int i = 0; i < kCells; ++i) {
      const bool hit = hits[std::size_t(j) * kCells + i] > 0;
      covered += hit;
      const bool inner = std::abs((i + 0.5) / kCells * 2 - 1) < 0.5 && std::abs((j + 0.5) / kCells * 2 - 1) < 0.5;
      centre += inner;
      centre_covered += inner && hit;
    }
  EXPECT_EQ(centre_covered, centre);  // the nadir squares around the targets
  EXPECT_GE(double(covered) / (kCells * kCells), 0.95);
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

// Three surfels in a 16 x 16 nadir view and one 100 m outside it.
splat::Surfels<float> ThreeInViewOneOutside() {
  splat::Surfels<float> s(4, 3);
  s.SetZero();
  s.quats.col(0).setOnes();
  s.log_scales.setConstant(float(std::log(1.5)));
  s.means_in_tile.row(0) << -2.0f, 1.0f, 0.0f;
  s.means_in_tile.row(1) << 1.0f, -1.0f, 0.5f;
  s.means_in_tile.row(2) << 0.5f, 0.5f, 1.0f;
  s.means_in_tile.row(3) << 100.0f, 0.0f, 0.0f;
  s.opacity_logits << -1.0f, 0.5f, 2.0f, float(std::log(0.3 / 0.7));  // the last: the candidates' upper layer
  s.features.setConstant(0.5f);
  return s;
}

splat::AffineCamera Nadir16() {
  splat::AffineCamera cam;
  cam.W << 1, 0, 0, 0, -1, 0;
  cam.b << 8, 8;
  cam.width = cam.height = 16;
  return cam;
}

// L_refine's opacity entropy acts on the surfels its geometric terms reach, and on no other (Adam would push an
// unreached surfel's opacity at the full rate on the entropy's tiny gradient alone).
TEST(Multiscale, RefineLossEntropyActsOnlyOnReachedSurfels) {
  const splat::Surfels<float> s = ThreeInViewOneOutside();
  OptimiseOptions o;
  o.refine.entropy_all = false;
  o.weights.refine_ent = 0;
  splat::Surfels<float> g0(4, 3), g1(4, 3);
  g0.SetZero();
  g1.SetZero();
  g1.opacity_logits.setConstant(1.0f);  // the gradient is added to what is there
  const double l0 = RefineLoss(s, Nadir16(), o, 1.0, &g0);
  const std::vector<char> reached = ReachedSurfels(g0);
  EXPECT_EQ(reached, (std::vector<char>{1, 1, 1, 0}));
  o.weights.refine_ent = 0.3;
  Eigen::VectorXf ge;
  const double ent = OpacityEntropyLoss<float>(s.opacity_logits, &ge);
  EXPECT_NEAR(RefineLoss(s, Nadir16(), o, 1.0, &g1), l0 + 0.3 * ent, 1e-12);
  for (int i = 0; i < 3; ++i) EXPECT_FLOAT_EQ(g1.opacity_logits(i), 1.0f + g0.opacity_logits(i) + 0.3f * ge(i));
  EXPECT_EQ(g1.opacity_logits(3), 1.0f);  // not reached: nothing added
  EXPECT_NE(ge(3), 0.0f);                 // although the entropy has a gradient there
  EXPECT_TRUE(g1.means_in_tile.row(3).isZero(0));
}

// The refinement step moves only the surfels its loss reaches, with its own moments: an unreached surfel keeps
// its values and its moments even when those carry momentum from earlier steps.
TEST(Multiscale, RefineStepUpdatesOnlyReachedSurfels) {
  splat::Surfels<float> s = ThreeInViewOneOutside();
  const splat::Surfels<float> before = s;
  OptimiseOptions o;
  o.refine.entropy_all = false;
  o.lr.rotations = 1e-3;
  RefineOptimiser opt;
  for (AdamGroup* g : {&opt.means, &opt.quats, &opt.scales, &opt.opacities}) {
    const std::size_t width = g == &opt.means ? 3 : g == &opt.quats ? 4 : g == &opt.scales ? 2 : 1;
    g->m.assign(4 * width, 0.01);  // momentum from earlier steps on every surfel
    g->v.assign(4 * width, 1e-4);
    g->step = 5;
  }
  const RefineOptimiser moments_before = opt;
  const double l = RefineStep(Nadir16(), o, 1.0, 1e-2, AdamOptions{}, &opt, &s);
  EXPECT_GT(l, 0.0);
  EXPECT_EQ(opt.means.step, 6);
  // The unreached surfel: values and moments as they were.
  EXPECT_EQ(s.means_in_tile.row(3), before.means_in_tile.row(3));
  EXPECT_EQ(s.quats.row(3), before.quats.row(3));
  EXPECT_EQ(s.log_scales.row(3), before.log_scales.row(3));
  EXPECT_EQ(s.opacity_logits(3), before.opacity_logits(3));
  for (int k = 0; k < 3; ++k)
    EXPECT_EQ(opt.means.m[9 + std::size_t(k)], moments_before.means.m[9 + std::size_t(k)]);
  EXPECT_EQ(opt.opacities.m[3], moments_before.opacities.m[3]);
  // The reached ones moved and their moments took the step.
  for (int i = 0; i < 3; ++i) {
    EXPECT_NE(s.means_in_tile.row(i), before.means_in_tile.row(i)) << i;
    EXPECT_NE(opt.opacities.m[std::size_t(i)], moments_before.opacities.m[std::size_t(i)]) << i;
  }
  EXPECT_EQ(s.features, before.features);  // geometry only
  // With the entropy on every surfel (the paper's L_ent, the default) the unreached surfel's opacity takes the
  // step too, its geometry still does not.
  o.refine.entropy_all = true;
  splat::Surfels<float> s2 = before;
  RefineOptimiser opt2 = moments_before;
  RefineStep(Nadir16(), o, 1.0, 1e-2, AdamOptions{}, &opt2, &s2);
  EXPECT_NE(s2.opacity_logits(3), before.opacity_logits(3));
  EXPECT_EQ(s2.means_in_tile.row(3), before.means_in_tile.row(3));
  EXPECT_EQ(s2.quats.row(3), before.quats.row(3));
  EXPECT_EQ(opt2.means.m[9], moments_before.means.m[9]);
}

}  // namespace
}  // namespace satsplat::optim
