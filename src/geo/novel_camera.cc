// Novel cameras (geo/affine.h's NovelCamera): Eigen and splat only, apart from the RPC fits (affine.cc, which
// need the tile frame's PROJ), so the trainer builds without PROJ (cluster/gpu_check).
#include <Eigen/Geometry>
#include <cmath>

#include "geo/affine.h"
#include "util/error.h"

namespace satsplat::geo {

splat::AffineCamera NovelCamera(const Eigen::Vector3d& target, double azimuth_deg, double elevation_deg,
                                double zoom, double scene_scale, int width, int height) {
  SATSPLAT_CHECK(elevation_deg > 0 && elevation_deg < 90, "novel camera elevation must be in (0, 90) deg, got {}",
                 elevation_deg);
  SATSPLAT_CHECK(zoom > 0 && scene_scale > 0, "novel camera zoom and scene scale must be positive");
  const double t = elevation_deg * M_PI / 180.0, p = azimuth_deg * M_PI / 180.0;
  const Eigen::Vector3d f(-std::cos(t) * std::sin(p), -std::cos(t) * std::cos(p), std::sin(t));
  const Eigen::Vector3d up(0, 0, -1);
  const Eigen::Vector3d u = f.cross(up).normalized();
  // The paper writes v = f x u, which makes u x v = f point back at the camera: a mirror image. u x f keeps
  // (u, v, viewing direction) right-handed so novel views read like the source images.
  const Eigen::Vector3d v = u.cross(f);
  splat::AffineCamera cam;
  cam.W.row(0) = zoom * scene_scale * u.transpose();
  cam.W.row(1) = zoom * scene_scale * v.transpose();
  cam.b = -cam.W * target + Eigen::Vector2d((width - 1) / 2.0, (height - 1) / 2.0);
  cam.width = width;
  cam.height = height;
  return cam;
}

}  // namespace satsplat::geo
