#include "photogrammetry/triangulate.h"

#include <gtest/gtest.h>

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

struct RoundTrip {
  double max_m = 0, max_affine_m = 0, max_rectified_m = 0, max_error_px = 0;
  int not_ok = 0;
};

// Each point through both RPCs, to the rectified images (left pixel, disparity), and back.
RoundTrip RunRoundTrip(const Rectification& r, const geo::TileFrame& frame, const geo::Box3& box,
                       const std::vector<Eigen::Vector3d>& pts) {
  const Triangulator t(r, frame, box);
  RoundTrip out;
  for (const auto& p : pts) {
    const Eigen::Vector3d llh = frame.LonLatHFromTile(p);
    const Eigen::Vector2d xl = r.left.rpc.Project(llh), xr = r.right.rpc.Project(llh);
    const Eigen::Vector2d ql = r.LeftToRectified(xl), qr = r.RightToRectified(xr);
    // Matches of a matcher lie on one rectified row: take the left row (the residual is below 0.1 px).
    const TriangulatedPoint a = t.FromPixels(xl, xr);
    const TriangulatedPoint b = t.FromRectified(ql, qr.x() - ql.x());
    out.not_ok += !a.ok();
    out.max_m = std::max(out.max_m, (a.p_tile - p).norm());
    out.max_error_px = std::max(out.max_error_px, a.error_px);
    // From the rectified match the row difference (the rectification residual) moves the point a little.
    EXPECT_TRUE(b.ok()) << StatusName(b.status);
    EXPECT_LT((b.p_tile - p).norm(), 0.1);
    out.max_rectified_m = std::max(out.max_rectified_m, (b.p_tile - p).norm());
    out.max_affine_m = std::max(out.max_affine_m, (t.Affine(xl, xr) - p).norm());
  }
  return out;
}

TEST(Triangulate, RoundTripWithinOneCentimetreOnSyntheticRpcs) {
  const SyntheticScene s;
  const StereoView l = SyntheticView("l", s.frame, s.box, 8, 30, 0);
  const StereoView rv = SyntheticView("r", s.frame, s.box, 18, 150, 12);
  const Rectification r = RectifyPair(l, rv, s.frame, s.box);
  const RoundTrip rt = RunRoundTrip(r, s.frame, s.box, RandomPoints(s.box, 300, 1));
  std::printf(
      "synthetic round trip: max %.2e m (affine closed form alone %.3f m, from the rectified match %.3f m), "
      "max error %.2e px\n",
      rt.max_m, rt.max_affine_m, rt.max_rectified_m, rt.max_error_px);
  EXPECT_EQ(rt.not_ok, 0);
  EXPECT_LT(rt.max_m, 0.01);
  EXPECT_LT(rt.max_error_px, 1e-3);
}

TEST(Triangulate, RoundTripWithinOneCentimetreOnTheRealJaxRpc) {
  const JaxScene s = MakeJaxScene();
  const Rectification r =
      RectifyPair(ViewOf(s.image), SyntheticView("r", s.frame, s.box, 20, 225, 7), s.frame, s.box);
  const RoundTrip rt = RunRoundTrip(r, s.frame, s.box, RandomPoints(s.box, 300, 2));
  std::printf(
      "JAX round trip: max %.2e m (affine closed form alone %.3f m, from the rectified match %.3f m), "
      "max error %.2e px\n",
      rt.max_m, rt.max_affine_m, rt.max_rectified_m, rt.max_error_px);
  EXPECT_EQ(rt.not_ok, 0);
  EXPECT_LT(rt.max_m, 0.01);
  EXPECT_LT(rt.max_error_px, 1e-3);
  // The RPC refinement matters: the affine cameras alone are off by more than the refined result.
  EXPECT_GT(rt.max_affine_m, rt.max_m);
}

TEST(Triangulate, ClosedFormIsExactForTheAffineCameras) {
  const SyntheticScene s;
  const Rectification r = RectifyPair(SyntheticView("l", s.frame, s.box, 8, 30, 0),
                                      SyntheticView("r", s.frame, s.box, 18, 150, 12), s.frame, s.box);
  TriangulationOptions o;
  o.refine_with_rpc = false;
  const Triangulator t(r, s.frame, s.box, o);
  for (const auto& p : RandomPoints(s.box, 50, 3)) {
    const TriangulatedPoint q = t.FromPixels(r.left_camera.Project(p), r.right_camera.Project(p));
    EXPECT_TRUE(q.ok());
    EXPECT_LT((q.p_tile - p).norm(), 1e-6);
    EXPECT_LT(q.error_px, 1e-6);
    EXPECT_EQ(q.iterations, 0);
  }
}

TEST(Triangulate, RejectsByEpipolarErrorAndAltitude) {
  const SyntheticScene s;
  const Rectification r = RectifyPair(SyntheticView("l", s.frame, s.box, 8, 30, 0),
                                      SyntheticView("r", s.frame, s.box, 18, 150, 12), s.frame, s.box);
  const Triangulator t(r, s.frame, s.box);
  const Eigen::Vector3d p(12, -30, 20);
  const Eigen::Vector3d llh = s.frame.LonLatHFromTile(p);
  const Eigen::Vector2d xl = r.left.rpc.Project(llh), xr = r.right.rpc.Project(llh);
  ASSERT_TRUE(t.FromPixels(xl, xr).ok());

  // Across the epipolar line: 3 rectified rows off (the rows of the right image, mapped back).
  const Eigen::Vector2d qr = r.RightToRectified(xr);
  const Eigen::Vector2d off = r.RightFromRectified(qr + Eigen::Vector2d(0, 3));
  const TriangulatedPoint bad = t.FromPixels(xl, off);
  EXPECT_EQ(bad.status, TriangulationStatus::kEpipolarError);
  EXPECT_GT(bad.error_px, kMaxTriangulationErrorPx);
  // Along it the match is only another height: no epipolar error.
  const Eigen::Vector2d along = r.RightFromRectified(qr + Eigen::Vector2d(1.5, 0));
  const TriangulatedPoint moved = t.FromPixels(xl, along);
  EXPECT_LT(moved.error_px, 0.1);
  EXPECT_GT(std::abs(moved.p_tile.z() - p.z()), 0.5);

  // Above the box's top.
  const Eigen::Vector3d high(12, -30, s.box.max.z() + 15);
  const Eigen::Vector3d llh_high = s.frame.LonLatHFromTile(high);
  const TriangulatedPoint h = t.FromPixels(r.left.rpc.Project(llh_high), r.right.rpc.Project(llh_high));
  EXPECT_EQ(h.status, TriangulationStatus::kOutsideAltitude);
  EXPECT_LT((h.p_tile - high).norm(), 0.05);  // the point is still computed
  TriangulationOptions o;
  o.altitude_margin_m = 20;
  EXPECT_TRUE(Triangulator(r, s.frame, s.box, o)
                  .FromPixels(r.left.rpc.Project(llh_high), r.right.rpc.Project(llh_high))
                  .ok());
}

TEST(Triangulate, OptionsCheckNamesTheKey) {
  TriangulationOptions o;
  o.max_error_px = 0;
  try {
    o.Check();
    ADD_FAILURE() << "no error";
  } catch (const OptionError& e) {
    EXPECT_EQ(e.key(), "max_error_px");
  }
  o = {};
  o.max_iterations = 0;
  EXPECT_THROW(o.Check(), OptionError);
  o = {};
  o.altitude_margin_m = -1;
  EXPECT_THROW(o.Check(), OptionError);
}

}  // namespace
}  // namespace satsplat::photogrammetry
