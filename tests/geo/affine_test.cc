#include "geo/affine.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "fixture.h"
#include "geo/frame.h"
#include "util/error.h"

namespace satsplat::geo {
namespace {

struct JaxFit {
  io::SatImage im;
  TileFrame frame;
  Box3 box;
};

JaxFit FitSetup() {
  io::SatImage im = testing::JaxFixture();
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (const auto& p : im.footprint_lonlat) c += p / double(im.footprint_lonlat.size());
  TileFrame frame = TileFrame::AtLonLat(c.x(), c.y(), 0.0);
  Box3 box{Eigen::Vector3d::Constant(1e30), Eigen::Vector3d::Constant(-1e30)};
  for (const auto& p : im.footprint_lonlat) {
    const Eigen::Vector3d t = frame.TileFromLonLatH({p.x(), p.y(), 0.0});
    box.min = box.min.cwiseMin(t);
    box.max = box.max.cwiseMax(t);
  }
  box.min.z() = *im.min_alt_m;
  box.max.z() = *im.max_alt_m;
  return {std::move(im), std::move(frame), box};
}

TEST(Affine, FitsTheRealJaxRpcBelowATenthOfAPixel) {
  const JaxFit s = FitSetup();
  const AffineFit fit = FitAffineCamera(s.im.rpc, s.frame, s.box, s.im.width, s.im.height);
  EXPECT_LT(fit.rms_px, 0.1);
  EXPECT_LT(fit.max_px, 0.5);
  EXPECT_LE(fit.rms_px, fit.max_px);
  // The fit must predict the RPC at points off the fitting grid too.
  for (double fx : {0.13, 0.5, 0.87}) {
    const Eigen::Vector3d p = s.box.min + Eigen::Vector3d(fx, 1 - fx, 0.3).cwiseProduct(s.box.max - s.box.min);
    const Eigen::Vector2d rpc = s.im.rpc.Project(s.frame.LonLatHFromTile(p));
    EXPECT_LT((fit.camera.Project(p) - rpc).norm(), 0.5);
  }
  // The box spans the image: its centre lands inside it.
  const Eigen::Vector2d c = fit.camera.Project(0.5 * (s.box.min + s.box.max));
  EXPECT_GT(c.x(), 0);
  EXPECT_LT(c.x(), s.im.width);
  EXPECT_GT(c.y(), 0);
  EXPECT_LT(c.y(), s.im.height);
}

TEST(Affine, ViewDirectionIsTheDownwardNullVector) {
  const JaxFit s = FitSetup();
  const splat::AffineCamera cam = FitAffineCamera(s.im.rpc, s.frame, s.box, s.im.width, s.im.height).camera;
  const Eigen::Vector3d d = cam.ViewDirection();
  EXPECT_NEAR(d.norm(), 1.0, 1e-12);
  EXPECT_LT(d.z(), 0.0);
  EXPECT_LT((cam.W * d).norm(), 1e-9);
  // Consistent with the RPC's incidence: the zenith of -d matches the view zenith angle.
  const auto inc = s.im.rpc.IncidenceAt(s.frame.LonLatHFromTile(0.5 * (s.box.min + s.box.max)));
  EXPECT_NEAR(std::acos(-d.z()) * 180 / M_PI, inc.zenith_deg, 0.5);
  // Depth grows away from the camera.
  EXPECT_GT(cam.Depth(Eigen::Vector3d(0, 0, 0)), cam.Depth(Eigen::Vector3d(0, 0, 10)));
}

TEST(Affine, NovelCameraOfThePaper) {
  const Eigen::Vector3d target(12.0, -7.0, 3.0);
  const double zoom = 5.0, scale = 2.0;  // 0.5 m GSD source images, 5x zoom
  const splat::AffineCamera cam = NovelCamera(target, 30.0, 60.0, zoom, scale, 256, 128);
  EXPECT_LT((cam.Project(target) - Eigen::Vector2d(127.5, 63.5)).norm(), 1e-9);
  EXPECT_NEAR(cam.W.row(0).norm(), zoom * scale, 1e-12);
  EXPECT_NEAR(cam.W.row(1).norm(), zoom * scale, 1e-12);
  EXPECT_NEAR(cam.W.row(0).dot(cam.W.row(1)), 0.0, 1e-12);
  // Viewing direction is -f of eq. direct_f.
  const double t = 60.0 * M_PI / 180, p = 30.0 * M_PI / 180;
  const Eigen::Vector3d f(-std::cos(t) * std::sin(p), -std::cos(t) * std::cos(p), std::sin(t));
  EXPECT_NEAR(cam.ViewDirection().dot(-f), 1.0, 1e-12);
  // Not mirrored: (u, v, viewing direction) is right-handed.
  const Eigen::Vector3d u = cam.W.row(0).transpose(), v = cam.W.row(1).transpose();
  EXPECT_GT(u.cross(v).dot(cam.ViewDirection()), 0.0);
  // Seen from the south (azimuth 0), north is up in the image and east is right.
  const splat::AffineCamera south = NovelCamera(target, 0.0, 80.0, 1.0, 1.0, 64, 64);
  EXPECT_LT(south.Project(target + Eigen::Vector3d(0, 1, 0)).y(), south.Project(target).y());
  EXPECT_GT(south.Project(target + Eigen::Vector3d(1, 0, 0)).x(), south.Project(target).x());
  EXPECT_THROW(NovelCamera(target, 0.0, 90.0, 1.0, 1.0, 64, 64), Error);
}

}  // namespace
}  // namespace satsplat::geo
