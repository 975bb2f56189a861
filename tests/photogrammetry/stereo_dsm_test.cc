// Rectification, matching, triangulation and fusion together on synthetic views of a textured scene: flat
// ground with one block building, rendered into each pair's rectified images through the pair's affine
// cameras.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "photogrammetry/fusion.h"
#include "photogrammetry/matcher.h"
#include "photogrammetry/rectify.h"
#include "photogrammetry/triangulate.h"
#include "stereo_views.h"

namespace satsplat::photogrammetry {
namespace {

using testing::SyntheticView;

constexpr double kGround = 5.0, kRoof = 20.0;
bool InBuilding(double x, double y) { return std::abs(x) <= 8.0 && std::abs(y) <= 6.0; }
double Surface(double x, double y) { return InBuilding(x, y) ? kRoof : kGround; }

// Ground texture: random sinusoids of 1 to 8 m wavelength over x, y.
class GroundTexture {
 public:
  GroundTexture() {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> f(0.125, 1.0), a(0, 2 * M_PI);
    for (int k = 0; k < 40; ++k) {
      const double fr = f(rng), th = a(rng);
      waves_.push_back({2 * M_PI * fr * std::cos(th), 2 * M_PI * fr * std::sin(th), a(rng)});
    }
  }
  double operator()(double x, double y) const {
    double v = 0;
    for (const auto& w : waves_) v += std::sin(w[0] * x + w[1] * y + w[2]);
    return 500.0 + 30.0 * v;
  }

 private:
  std::vector<std::array<double, 3>> waves_;
};

// The scene seen through `cam` at each rectified pixel of `from_rect` (rectified -> image pixel): the first
// surface point along the viewing ray, marching down from the roof.
template <typename FromRect>
io::Image RenderRectified(const splat::AffineCamera& cam, FromRect&& from_rect, int width, int height,
                          const GroundTexture& tex) {
  io::Image out(width, height, 1);
  const Eigen::Matrix2d A = cam.W.leftCols<2>();
  const Eigen::Matrix2d Ainv = A.inverse();
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c) {
      const Eigen::Vector2d px = from_rect(Eigen::Vector2d(c, r));
      const auto xy_at = [&](double h) -> Eigen::Vector2d { return Ainv * (px - cam.b - cam.W.col(2) * h); };
      Eigen::Vector2d hit = xy_at(kGround);
      for (double h = kRoof; h > kGround; h -= 0.05) {
        const Eigen::Vector2d xy = xy_at(h);
        if (Surface(xy.x(), xy.y()) >= h) {
          hit = xy;
          break;
        }
      }
      out.at(0, r, c) = float(tex(hit.x(), hit.y()));
    }
  return out;
}

TEST(StereoDsm, SyntheticBuildingFromTwoPairs) {
  const testing::SyntheticScene scene;
  const geo::Box3 box{Eigen::Vector3d(-30, -30, 0), Eigen::Vector3d(30, 30, 30)};
  const StereoView a = SyntheticView("a", scene.frame, box, 10.0, 90.0, 0.0);
  const StereoView b = SyntheticView("b", scene.frame, box, 10.0, 270.0, 0.0);
  const StereoView c = SyntheticView("c", scene.frame, box, 6.0, 0.0, 0.0);
  const GroundTexture tex;
  std::vector<PairPoints> pairs;
  for (const auto& [l, r] : {std::pair{&a, &b}, std::pair{&a, &c}}) {
    const Rectification rect = RectifyPair(*l, *r, scene.frame, box);
    const io::Image left = RenderRectified(
        rect.left_camera, [&](const Eigen::Vector2d& q) { return rect.LeftFromRectified(q); }, rect.width,
        rect.height, tex);
    const io::Image right = RenderRectified(
        rect.right_camera, [&](const Eigen::Vector2d& q) { return rect.RightFromRectified(q); }, rect.width,
        rect.height, tex);
    SgbmMatcher matcher;
    const DisparityMap d = matcher.Match(left, right, rect.disparity);
    std::printf("pair %s-%s: %d x %d, range [%.2f, %.2f], valid %.3f\n", l->name.c_str(), r->name.c_str(),
                rect.width, rect.height, rect.disparity.min, rect.disparity.max, d.ValidFraction());
    EXPECT_GT(d.ValidFraction(), 0.7);
    Triangulator tri(rect, scene.frame, box);
    PairPoints pts{l->name + "-" + r->name, {}};
    for (int row = 0; row < d.height; ++row)
      for (int col = 0; col < d.width; ++col) {
        const float v = d.at(row, col);
        if (!std::isfinite(v)) continue;
        const TriangulatedPoint p = tri.FromRectified(Eigen::Vector2d(col, row), v);
        if (p.ok()) pts.points.push_back(p.p_tile);
      }
    pairs.push_back(std::move(pts));
  }
  const Eigen::AlignedBox2d tile(Eigen::Vector2d(-20, -20), Eigen::Vector2d(20, 20));
  FusionOptions o;
  o.fill_small_holes = o.fill_large_holes = false;
  const FusedDsm f = FuseDsm(pairs, tile, o);
  std::vector<double> err;
  for (int r = 0; r < f.grid.dsm.height; ++r)
    for (int col = 0; col < f.grid.dsm.width; ++col) {
      if (!f.grid.Valid(r, col)) continue;
      const double x = f.grid.X(col), y = f.grid.Y(r);
      // Away from the walls, where a matching window straddles both heights.
      if (std::abs(std::abs(x) - 8.0) < 2.0 && std::abs(y) < 8.0) continue;
      if (std::abs(std::abs(y) - 6.0) < 2.0 && std::abs(x) < 10.0) continue;
      err.push_back(std::abs(f.grid.dsm.at(0, r, col) - Surface(x, y)));
    }
  ASSERT_FALSE(err.empty());
  std::sort(err.begin(), err.end());
  const double median = err[err.size() / 2], p90 = err[err.size() * 9 / 10];
  std::printf("fused: completeness %.3f, median |error| %.3f m, 90th percentile %.3f m\n", f.stats.completeness,
              median, p90);
  // The completeness goal before filling (85 %); a clean scene must be far better than the 1.2 m
  // MAE goal on `small`.
  EXPECT_GT(f.stats.completeness, 0.85);
  EXPECT_LT(median, 0.25);
  EXPECT_LT(p90, 1.0);
}

}  // namespace
}  // namespace satsplat::photogrammetry
