#include "render/novel_views.h"

#include <cmath>

#include "geo/affine.h"
#include "util/error.h"

namespace satsplat::render {

void CheckViewAngles(const ViewAngles& v) {
  SATSPLAT_CHECK(std::isfinite(v.azimuth_deg), "view azimuth must be a finite number of degrees, got {}",
                 v.azimuth_deg);
  SATSPLAT_CHECK(v.elevation_deg > 0 && v.elevation_deg <= 90, "view elevation must be in (0, 90] degrees, got {}",
                 v.elevation_deg);
  SATSPLAT_CHECK(std::isfinite(v.zoom) && v.zoom > 0, "view zoom must be positive, got {}", v.zoom);
}

splat::AffineCamera ViewCamera(const Eigen::Vector3d& target, const ViewAngles& view, double gsd_m, int width,
                               int height) {
  CheckViewAngles(view);
  SATSPLAT_CHECK(gsd_m > 0 && std::isfinite(gsd_m), "view GSD must be positive, got {}", gsd_m);
  SATSPLAT_CHECK(width > 0 && height > 0, "view size must be positive, got {}x{}", width, height);
  if (view.elevation_deg < 90) {
    return geo::NovelCamera(target, view.azimuth_deg, view.elevation_deg, view.zoom, 1.0 / gsd_m, width, height);
  }
  const double p = view.azimuth_deg * M_PI / 180.0;
  const Eigen::Vector3d u(std::cos(p), -std::sin(p), 0), v(-std::sin(p), -std::cos(p), 0);
  splat::AffineCamera cam;
  cam.W.row(0) = view.zoom / gsd_m * u.transpose();
  cam.W.row(1) = view.zoom / gsd_m * v.transpose();
  cam.b = -cam.W * target + Eigen::Vector2d((width - 1) / 2.0, (height - 1) / 2.0);
  cam.width = width;
  cam.height = height;
  return cam;
}

std::vector<ViewAngles> OrbitViews(int count, double elevation_deg, double zoom, double start_azimuth_deg) {
  SATSPLAT_CHECK(count >= 1, "an orbit needs at least one view, got {}", count);
  std::vector<ViewAngles> out;
  for (int k = 0; k < count; ++k) {
    ViewAngles v{start_azimuth_deg + 360.0 * k / count, elevation_deg, zoom};
    CheckViewAngles(v);
    out.push_back(v);
  }
  return out;
}

std::vector<ViewAngles> ZoomSteps(const ViewAngles& view, int steps) {
  SATSPLAT_CHECK(steps >= 2, "a zoom sequence needs at least 2 steps, got {}", steps);
  CheckViewAngles(view);
  std::vector<ViewAngles> out;
  for (int k = 0; k < steps; ++k) {
    ViewAngles v = view;
    v.zoom = std::pow(view.zoom, double(k) / (steps - 1));
    out.push_back(v);
  }
  return out;
}

}  // namespace satsplat::render
