#include "splat/sun_camera.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace satsplat::splat {

Eigen::Vector3d SunDirectionInTile(double azimuth_deg, double elevation_deg) {
  constexpr double kDegToRad = 3.14159265358979323846 / 180.0;
  const double az = azimuth_deg * kDegToRad, el = elevation_deg * kDegToRad;
  return Eigen::Vector3d(std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el));
}

AffineCamera MakeSunCamera(const AffineCamera& main, const Eigen::Vector3d& sun_dir_in_tile, int margin_px) {
  if (!(sun_dir_in_tile.z() > 1e-6)) {
    throw std::invalid_argument("splat::MakeSunCamera: the sun must be above the horizon (sun_dir.z = " +
                                std::to_string(sun_dir_in_tile.z()) + ")");
  }
  if (margin_px < 0) throw std::invalid_argument("splat::MakeSunCamera: negative margin");
  const Eigen::Matrix3d slide =
      Eigen::Matrix3d::Identity() - sun_dir_in_tile * Eigen::RowVector3d(0, 0, 1) / sun_dir_in_tile.z();
  AffineCamera sun;
  sun.W = main.W * slide;
  sun.b = main.b + Eigen::Vector2d::Constant(margin_px);
  sun.width = main.width + 2 * margin_px;
  sun.height = main.height + 2 * margin_px;
  return sun;
}

}  // namespace satsplat::splat
