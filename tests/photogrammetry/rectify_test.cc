#include "photogrammetry/rectify.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <random>

#include "stereo_views.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {
namespace {

using testing::JaxScene;
using testing::MakeJaxScene;
using testing::SyntheticScene;
using testing::SyntheticView;

using testing::RandomPoints;

struct RowCheck {
  double max_px = 0;
  bool inside = true;  // every point inside the rectified images
};

// Rows apart after rectification, measured independently of RectifyPair's own figure.
RowCheck CheckRows(const Rectification& r, const geo::TileFrame& frame, const std::vector<Eigen::Vector3d>& pts) {
  RowCheck c;
  for (const auto& p : pts) {
    const Eigen::Vector3d llh = frame.LonLatHFromTile(p);
    const Eigen::Vector2d a = r.LeftToRectified(r.left.rpc.Project(llh));
    const Eigen::Vector2d b = r.RightToRectified(r.right.rpc.Project(llh));
    c.max_px = std::max(c.max_px, std::abs(a.y() - b.y()));
    for (const auto& q : {a, b}) {
      c.inside = c.inside && q.x() >= 0 && q.y() >= 0 && q.x() <= r.width - 1 && q.y() <= r.height - 1;
    }
  }
  return c;
}

TEST(Rectify, RealJaxRpcResidualBelowATenthOfAPixel) {
  const JaxScene s = MakeJaxScene();
  const StereoView jax = ViewOf(s.image);
  // The second view: a synthetic satellite 20 deg off nadir towards the south-west, image axes turned by 7 deg,
  // so that the epipolar lines are oblique in both images.
  const StereoView other = SyntheticView("synthetic", s.frame, s.box, 20.0, 225.0, 7.0);
  const Rectification r = RectifyPair(jax, other, s.frame, s.box);
  std::printf(
      "JAX fixture + synthetic view over %.0f x %.0f m, heights [%.0f, %.0f]: residual max %.4f px, rms "
      "%.4f px\n",
      s.box.max.x() - s.box.min.x(), s.box.max.y() - s.box.min.y(), s.box.min.z(), s.box.max.z(),
      r.residual_max_px, r.residual_rms_px);
  EXPECT_LT(r.residual_max_px, kMaxRectificationResidualPx);
  EXPECT_LE(r.residual_rms_px, r.residual_max_px);
  EXPECT_FALSE(r.needs_subdivision);
  const RowCheck c = CheckRows(r, s.frame, RandomPoints(s.box, 500, 1));
  std::printf("  off-grid check: max rows apart %.4f px\n", c.max_px);
  EXPECT_LT(c.max_px, kMaxRectificationResidualPx);
  EXPECT_TRUE(c.inside);
  // Both orders work.
  const Rectification swapped = RectifyPair(other, jax, s.frame, s.box);
  EXPECT_LT(swapped.residual_max_px, kMaxRectificationResidualPx);
  EXPECT_LT(CheckRows(swapped, s.frame, RandomPoints(s.box, 200, 2)).max_px, kMaxRectificationResidualPx);
}

TEST(Rectify, RealJaxRpcPairedWithATiltedCopyOfItself) {
  // Both views carry the real RPC's higher-order terms: the second is the fixture with its line of sight tilted
  // by changing the height terms of the numerators (+0.35 px/m in columns, -0.25 px/m in rows, about 12 deg).
  const JaxScene s = MakeJaxScene();
  StereoView tilted = ViewOf(s.image);
  tilted.name = "tilted";
  geo::RpcModel& m = tilted.rpc;
  m.col_num[3] += 0.35 * m.alt_scale / m.col_scale;
  m.row_num[3] += -0.25 * m.alt_scale / m.row_scale;
  const Rectification r = RectifyPair(ViewOf(s.image), tilted, s.frame, s.box);
  const RowCheck c = CheckRows(r, s.frame, RandomPoints(s.box, 500, 11));
  std::printf("JAX fixture + tilted copy: residual max %.4f px, rms %.4f px, off-grid %.4f px\n",
              r.residual_max_px, r.residual_rms_px, c.max_px);
  EXPECT_LT(r.residual_max_px, kMaxRectificationResidualPx);
  EXPECT_LT(c.max_px, kMaxRectificationResidualPx);
  EXPECT_TRUE(c.inside);
  EXPECT_GT(r.disparity.altitude_max - r.disparity.altitude_min, 10.0);  // 57 m of heights, ~0.4 px/m
}

TEST(Rectify, SyntheticRpcsResidualBelowATenthOfAPixel) {
  const SyntheticScene s;
  struct Geometry {
    double zen_l, az_l, yaw_l, zen_r, az_r, yaw_r;
  };
  for (const Geometry& g :
       {Geometry{5, 10, 0, 20, 100, 0}, Geometry{12, 300, -15, 18, 160, 25}, Geometry{25, 45, 3, 10, 200, -8}}) {
    const StereoView l = SyntheticView("l", s.frame, s.box, g.zen_l, g.az_l, g.yaw_l);
    const StereoView rv = SyntheticView("r", s.frame, s.box, g.zen_r, g.az_r, g.yaw_r);
    const Rectification r = RectifyPair(l, rv, s.frame, s.box);
    const RowCheck c = CheckRows(r, s.frame, RandomPoints(s.box, 500, 3));
    std::printf("synthetic (%g, %g, %g) / (%g, %g, %g): residual max %.5f px, rms %.5f px, off-grid %.5f px\n",
                g.zen_l, g.az_l, g.yaw_l, g.zen_r, g.az_r, g.yaw_r, r.residual_max_px, r.residual_rms_px,
                c.max_px);
    EXPECT_LT(r.residual_max_px, kMaxRectificationResidualPx);
    EXPECT_LT(c.max_px, kMaxRectificationResidualPx);
    EXPECT_TRUE(c.inside);

    // The left map is a rotation and a scale; the right map's rows have the left's scale.
    const Eigen::Matrix2d Ll = r.left_map.leftCols<2>();
    const Eigen::Matrix2d LtL = Ll.transpose() * Ll;
    EXPECT_GT(Ll.determinant(), 0);
    EXPECT_NEAR(LtL(0, 1), 0.0, 1e-9);
    EXPECT_NEAR(LtL(0, 0), LtL(1, 1), 1e-9);
    EXPECT_NEAR(r.right_map.row(1).head<2>().norm() / r.left_map.row(1).head<2>().norm(), 1.0, 0.05);
    // The common scale is balanced: the geometric mean of the two row scales is 1.
    EXPECT_NEAR(r.right_map.row(1).head<2>().norm() * r.left_map.row(1).head<2>().norm(), 1.0, 1e-9);

    // The fundamental matrix holds on matches (relative to the pixel magnitudes).
    for (const auto& p : RandomPoints(s.box, 20, 4)) {
      const Eigen::Vector3d llh = s.frame.LonLatHFromTile(p);
      const Eigen::Vector3d xl = r.left.rpc.Project(llh).homogeneous(),
                            xr = r.right.rpc.Project(llh).homogeneous();
      const double scale = r.fundamental.topRightCorner<2, 1>().norm();
      EXPECT_LT(std::abs(xr.dot(r.fundamental * xl)) / scale, kMaxRectificationResidualPx);
    }

    // Disparity measures height: zero on the middle altitude, of opposite signs at the bounds, affine in z.
    const double zmid = 0.5 * (s.box.min.z() + s.box.max.z());
    for (const auto& q : RandomPoints(s.box, 20, 5)) {
      const double d_lo = DisparityOf(r, s.frame, {q.x(), q.y(), s.box.min.z()});
      const double d_mid = DisparityOf(r, s.frame, {q.x(), q.y(), zmid});
      const double d_hi = DisparityOf(r, s.frame, {q.x(), q.y(), s.box.max.z()});
      EXPECT_NEAR(d_mid, 0.0, 0.05);
      EXPECT_LT(d_lo * d_hi, 0.0);
      EXPECT_NEAR(d_lo + d_hi, 2 * d_mid, 0.05);
    }
  }
}

TEST(Rectify, DisparityRangeFromTheAltitudeBoundsContainsTheirPoints) {
  for (bool jax : {false, true}) {
    const SyntheticScene syn;
    const JaxScene js = MakeJaxScene();
    const geo::TileFrame& frame = jax ? js.frame : syn.frame;
    const geo::Box3& box = jax ? js.box : syn.box;
    const StereoView l = jax ? ViewOf(js.image) : SyntheticView("l", frame, box, 8, 30, 0);
    const StereoView rv = SyntheticView("r", frame, box, 22, 140, 5);
    const Rectification r = RectifyPair(l, rv, frame, box);
    EXPECT_FALSE(r.disparity.tie_min.has_value());
    EXPECT_FALSE(r.disparity.widened);
    EXPECT_EQ(r.disparity.min, r.disparity.altitude_min);
    EXPECT_EQ(r.disparity.max, r.disparity.altitude_max);
    EXPECT_GT(r.disparity.max - r.disparity.min, 1.0);
    for (const auto& q : RandomPoints(box, 300, 6)) {
      for (double z : {box.min.z(), box.max.z()}) {
        const double d = DisparityOf(r, frame, {q.x(), q.y(), z});
        EXPECT_GE(d, r.disparity.min - 1e-6);
        EXPECT_LE(d, r.disparity.max + 1e-6);
      }
    }
    // The range is not wider than needed: its ends are reached at the altitude bounds (within the RPCs' small
    // departure from an affine map).
    double lo = INFINITY, hi = -INFINITY;
    for (int k = 0; k < 8; ++k) {
      const Eigen::Vector3d corner((k & 1) ? box.max.x() : box.min.x(), (k & 2) ? box.max.y() : box.min.y(),
                                   (k & 4) ? box.max.z() : box.min.z());
      const double d = DisparityOf(r, frame, corner);
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
    EXPECT_NEAR(lo, r.disparity.min, 0.1);
    EXPECT_NEAR(hi, r.disparity.max, 0.1);
  }
}

std::vector<PixelMatch> TiePointsAt(const Rectification& r, const geo::TileFrame& frame,
                                    const std::vector<Eigen::Vector3d>& pts) {
  std::vector<PixelMatch> out;
  for (const auto& p : pts) {
    const Eigen::Vector3d llh = frame.LonLatHFromTile(p);
    out.push_back({r.left.rpc.Project(llh), r.right.rpc.Project(llh)});
  }
  return out;
}

TEST(Rectify, TiePointsNarrowTheRangeAndWidenItRatherThanClip) {
  const SyntheticScene s;
  const StereoView l = SyntheticView("l", s.frame, s.box, 10, 60, 0);
  const StereoView rv = SyntheticView("r", s.frame, s.box, 15, 250, 10);
  const Rectification plain = RectifyPair(l, rv, s.frame, s.box);
  // Tie points of a scene between 10 and 20 m: the range shrinks to theirs plus the margin.
  geo::Box3 scene = s.box;
  scene.min.z() = 10;
  scene.max.z() = 20;
  const std::vector<Eigen::Vector3d> pts = RandomPoints(scene, 50, 8);
  const Rectification r = RectifyPair(l, rv, s.frame, s.box, TiePointsAt(plain, s.frame, pts));
  EXPECT_EQ(r.tie_points_used, 50);
  EXPECT_EQ(r.tie_points_rejected, 0);
  ASSERT_TRUE(r.disparity.tie_min && r.disparity.tie_max);
  EXPECT_FALSE(r.disparity.widened);
  EXPECT_NEAR(r.disparity.min, std::max(*r.disparity.tie_min - kDisparityMarginPx, r.disparity.altitude_min),
              1e-9);
  EXPECT_NEAR(r.disparity.max, std::min(*r.disparity.tie_max + kDisparityMarginPx, r.disparity.altitude_max),
              1e-9);
  EXPECT_LT(r.disparity.max - r.disparity.min, plain.disparity.max - plain.disparity.min);
  for (const auto& p : pts) {
    const double d = DisparityOf(r, s.frame, p);
    EXPECT_GE(d, *r.disparity.tie_min - 1e-9);
    EXPECT_LE(d, *r.disparity.tie_max + 1e-9);
  }

  // A tie point 25 m above the box's top, or below its bottom: kept by widening, with a warning.
  for (double z : {s.box.max.z() + 25.0, s.box.min.z() - 25.0}) {
    std::vector<Eigen::Vector3d> outside = pts;
    outside.push_back({5.0, -7.0, z});
    const Rectification w = RectifyPair(l, rv, s.frame, s.box, TiePointsAt(plain, s.frame, outside));
    EXPECT_TRUE(w.disparity.widened);
    ASSERT_FALSE(w.warnings.empty());
    EXPECT_NE(w.warnings.back().find("widened"), std::string::npos) << w.warnings.back();
    const double d = DisparityOf(w, s.frame, outside.back());
    EXPECT_GE(d, w.disparity.min);
    EXPECT_LE(d, w.disparity.max);
    EXPECT_TRUE(d < w.disparity.altitude_min || d > w.disparity.altitude_max);
  }
}

TEST(Rectify, RowRegistrationFromTiePointsAndOutlierRejection) {
  const SyntheticScene s;
  const StereoView l = SyntheticView("l", s.frame, s.box, 10, 60, 0);
  const StereoView rv = SyntheticView("r", s.frame, s.box, 15, 250, 10);
  const Rectification plain = RectifyPair(l, rv, s.frame, s.box);
  // The right image's RPC is off by 0.8 px (a bias the adjustment did not remove): shift its tie points.
  std::vector<PixelMatch> ties = TiePointsAt(plain, s.frame, RandomPoints(s.box, 40, 9));
  const Eigen::Vector2d bias(0.3, 0.8);
  for (auto& t : ties) t.right += bias;
  // Two outliers far off their epipolar lines.
  ties.push_back({ties[0].left, ties[0].right + Eigen::Vector2d(0, 6)});
  ties.push_back({ties[1].left, ties[1].right + Eigen::Vector2d(4, -5)});
  const Rectification r = RectifyPair(l, rv, s.frame, s.box, ties);
  EXPECT_EQ(r.tie_points_rejected, 2);
  EXPECT_EQ(r.tie_points_used, 40);
  EXPECT_GT(std::abs(r.row_offset_px), 0.3);
  for (std::size_t k = 0; k < 40; ++k) {
    EXPECT_NEAR(r.LeftToRectified(ties[k].left).y(), r.RightToRectified(ties[k].right).y(), 0.02);
  }
  // The registration moved the right rows only: the left map is the same up to the window's whole-pixel origin.
  EXPECT_LT((r.left_map.leftCols<2>() - plain.left_map.leftCols<2>()).norm(), 1e-12);
  const Eigen::Vector2d shift = r.left_map.col(2) - plain.left_map.col(2);
  EXPECT_LT((shift - shift.array().round().matrix()).norm(), 1e-9);

  // Without the row registration the biased tie points are off their epipolar lines: none is used, and the range
  // falls back on the altitude bounds.
  RectificationOptions no_rows;
  no_rows.register_rows = false;
  std::vector<PixelMatch> far(ties.begin(), ties.begin() + 40);  // without the two outliers
  for (auto& t : far) t.right += Eigen::Vector2d(0, 2.0);
  const Rectification u = RectifyPair(l, rv, s.frame, s.box, far, no_rows);
  EXPECT_EQ(u.row_offset_px, 0.0);
  EXPECT_EQ(u.tie_points_used, 0);
  EXPECT_FALSE(u.disparity.tie_min.has_value());
  EXPECT_EQ(u.disparity.min, u.disparity.altitude_min);

  // Columns: registered to a median disparity of zero when asked.
  RectificationOptions o;
  o.register_columns = true;
  const Rectification c = RectifyPair(l, rv, s.frame, s.box, ties, o);
  std::vector<double> d;
  for (std::size_t k = 0; k < 40; ++k) {
    d.push_back(c.RightToRectified(ties[k].right).x() - c.LeftToRectified(ties[k].left).x());
  }
  std::sort(d.begin(), d.end());
  EXPECT_NEAR(0.5 * (d[19] + d[20]), 0.0, 1e-9);
  EXPECT_NE(c.column_offset_px, 0.0);
}

TEST(Rectify, ResidualAboveTheLimitFailsOrAsksForSubdivision) {
  const SyntheticScene s;
  const StereoView l = SyntheticView("l", s.frame, s.box, 10, 60, 0);
  const StereoView rv = SyntheticView("r", s.frame, s.box, 15, 250, 10);
  RectificationOptions o;
  o.max_residual_px = 1e-9;  // below any real residual
  try {
    RectifyPair(l, rv, s.frame, s.box, {}, o);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("epipolar residual"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("smaller box"), std::string::npos) << e.what();
  }
  o.residual_policy = ResidualPolicy::kReport;
  const Rectification r = RectifyPair(l, rv, s.frame, s.box, {}, o);
  EXPECT_TRUE(r.needs_subdivision);
  EXPECT_FALSE(r.warnings.empty());
  EXPECT_FALSE(RectifyPair(l, rv, s.frame, s.box).needs_subdivision);
}

TEST(Rectify, SubdividesABoxTooLargeForOneAffineMap) {
  // The JAX fixture over twice its footprint (about 560 x 510 m): one affine map leaves more than 0.1 px.
  const JaxScene s = MakeJaxScene();
  geo::Box3 big = s.box;
  const Eigen::Vector3d c = 0.5 * (s.box.min + s.box.max), h = 0.5 * (s.box.max - s.box.min);
  big.min.head<2>() = (c - 2 * h).head<2>();
  big.max.head<2>() = (c + 2 * h).head<2>();
  const StereoView jax = ViewOf(s.image);
  const StereoView other = SyntheticView("synthetic", s.frame, big, 20.0, 225.0, 7.0);
  RectificationOptions report;
  report.residual_policy = ResidualPolicy::kReport;
  const Rectification whole = RectifyPair(jax, other, s.frame, big, {}, report);
  std::printf("JAX over 2x its footprint: residual %.4f px in one piece\n", whole.residual_max_px);
  ASSERT_TRUE(whole.needs_subdivision);
  EXPECT_THROW(RectifyPair(jax, other, s.frame, big), Error);
  EXPECT_THROW(RectifySubdivided(jax, other, s.frame, big, {}, {}, 0), Error);

  // Tie points spread over the box: each piece keeps those it sees.
  std::vector<PixelMatch> ties;
  for (const auto& p : RandomPoints(big, 200, 12)) {
    const Eigen::Vector3d llh = s.frame.LonLatHFromTile(p);
    ties.push_back({jax.rpc.Project(llh), other.rpc.Project(llh)});
  }
  const std::vector<RectifiedPiece> pieces = RectifySubdivided(jax, other, s.frame, big, ties);
  ASSERT_GE(pieces.size(), 4u);
  double area = 0, worst = 0;
  int with_ties = 0;
  for (const auto& p : pieces) {
    worst = std::max(worst, p.rect.residual_max_px);
    EXPECT_LT(p.rect.residual_max_px, kMaxRectificationResidualPx);
    EXPECT_LT(CheckRows(p.rect, s.frame, RandomPoints(p.box, 100, 13)).max_px, kMaxRectificationResidualPx);
    area += (p.box.max.x() - p.box.min.x()) * (p.box.max.y() - p.box.min.y());
    EXPECT_EQ(p.box.min.z(), big.min.z());
    EXPECT_EQ(p.box.max.z(), big.max.z());
    with_ties += p.rect.tie_points_used > 0;
  }
  std::printf("  %zu pieces, worst residual %.4f px\n", pieces.size(), worst);
  EXPECT_NEAR(area, (big.max.x() - big.min.x()) * (big.max.y() - big.min.y()), 1e-6);
  EXPECT_EQ(with_ties, int(pieces.size()));
}

TEST(Rectify, ParallelViewsAreRefused) {
  const SyntheticScene s;
  const StereoView l = SyntheticView("l", s.frame, s.box, 10, 60, 0);
  StereoView same = l;
  same.name = "copy";
  EXPECT_THROW(RectifyPair(l, same, s.frame, s.box), Error);
}

TEST(Rectify, OptionsCheckNamesTheKey) {
  RectificationOptions o;
  o.samples_z = 1;
  try {
    o.Check();
    ADD_FAILURE() << "no error";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "samples_z");
  }
  o = {};
  o.disparity_margin_px = -1;
  EXPECT_THROW(o.Check(), OptionError);
  o = {};
  o.max_residual_px = 0;
  EXPECT_THROW(o.Check(), OptionError);
}

TEST(Rectify, ResamplesAWindowBilinearly) {
  const SyntheticScene s;
  const StereoView l = SyntheticView("l", s.frame, s.box, 10, 60, 0);
  const StereoView rv = SyntheticView("r", s.frame, s.box, 15, 250, 25);
  const Rectification r = RectifyPair(l, rv, s.frame, s.box);
  // A two-band image whose values are affine in the pixel: bilinear interpolation reproduces them exactly.
  auto f0 = [](const Eigen::Vector2d& px) { return 2.0 * px.x() + 3.0 * px.y() + 1.0; };
  auto f1 = [](const Eigen::Vector2d& px) { return -0.5 * px.x() + 0.25 * px.y(); };
  const PixelWindow where = SourceWindow(r.right_map, r.width, r.height, rv.width, rv.height);
  ASSERT_FALSE(where.empty());
  EXPECT_GE(where.col0, 0);
  EXPECT_GE(where.row0, 0);
  EXPECT_LE(where.col0 + where.width, rv.width);
  EXPECT_LE(where.row0 + where.height, rv.height);
  io::Image window(where.width, where.height, 2);
  for (int row = 0; row < where.height; ++row) {
    for (int col = 0; col < where.width; ++col) {
      const Eigen::Vector2d px(col + where.col0, row + where.row0);
      window.at(0, row, col) = float(f0(px));
      window.at(1, row, col) = float(f1(px));
    }
  }
  const io::Image out = ResampleRectified(window, where, r.right_map, r.width, r.height);
  ASSERT_EQ(out.width, r.width);
  ASSERT_EQ(out.height, r.height);
  ASSERT_EQ(out.bands, 2);
  int inside = 0, outside = 0;
  for (int row = 0; row < r.height; ++row) {
    for (int col = 0; col < r.width; ++col) {
      const Eigen::Vector2d src = r.RightFromRectified(Eigen::Vector2d(col, row));
      const bool in_image = src.x() >= 0 && src.y() >= 0 && src.x() <= rv.width - 1 && src.y() <= rv.height - 1;
      if (in_image) {
        ++inside;
        ASSERT_NEAR(out.at(0, row, col), f0(src), 1e-3 * (1 + std::abs(f0(src))));
        ASSERT_NEAR(out.at(1, row, col), f1(src), 1e-3 * (1 + std::abs(f1(src))));
      } else {
        ++outside;
        ASSERT_TRUE(std::isnan(out.at(0, row, col)) && std::isnan(out.at(1, row, col)));
      }
    }
  }
  EXPECT_GT(inside, r.width * r.height / 2);
  EXPECT_GT(outside, 0);  // the rectified image's corners lie outside the rotated source image
  // A window that does not match its description is refused.
  EXPECT_THROW(ResampleRectified(io::Image(3, 3, 1), where, r.right_map, r.width, r.height), Error);
}

}  // namespace
}  // namespace satsplat::photogrammetry
