// The sun's direction and camera (geo/sun.h): Eigen and splat only, apart from the solar position's ERFA
// (sun.cc), so the trainer builds without ERFA (cluster/gpu_check).
#include <algorithm>
#include <cmath>

#include "geo/sun.h"
#include "util/error.h"

namespace satsplat::geo {

Eigen::Vector3d SunDirection(double azimuth_deg, double elevation_deg) {
  return splat::SunDirectionInTile(azimuth_deg, elevation_deg);
}

Eigen::Vector2d SunAnglesFromDirection(const Eigen::Vector3d& s) {
  const Eigen::Vector3d u = s.normalized();
  double az = std::atan2(u.x(), u.y()) * 180.0 / M_PI;
  if (az < 0) az += 360.0;
  return {az, std::asin(std::clamp(u.z(), -1.0, 1.0)) * 180.0 / M_PI};
}

splat::SunCamera MakeSunCamera(const splat::AffineCamera& main, const Eigen::Vector3d& sun_dir,
                               const SunCameraOptions& options) {
  SATSPLAT_CHECK(sun_dir.z() > splat::kMinSunDirectionZ, "the sun must be above the horizon (direction z = {})",
                 sun_dir.z());
  SATSPLAT_CHECK(options.margin_factor >= 1.0, "sun camera margin factor must be >= 1, got {}",
                 options.margin_factor);
  return splat::MakeSunCamera(main, sun_dir, static_cast<int>(std::ceil(main.width * options.margin_factor)),
                              static_cast<int>(std::ceil(main.height * options.margin_factor)));
}

}  // namespace satsplat::geo
