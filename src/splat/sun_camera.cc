#include "splat/sun_camera.h"

#include <cmath>
#include <stdexcept>
#include <string>

namespace satsplat::splat {

Eigen::Vector3d SunDirectionInTile(double azimuth_deg, double elevation_deg) {
  constexpr double kPi = 3.14159265358979323846;
  const double az = azimuth_deg * kPi / 180.0, el = elevation_deg * kPi / 180.0;
  return Eigen::Vector3d(std::sin(az) * std::cos(el), std::cos(az) * std::cos(el), std::sin(el));
}

SunCamera MakeSunCamera(const AffineCamera& main, const Eigen::Vector3d& sun_dir, int sun_width, int sun_height) {
  if (!(sun_dir.z() > kMinSunDirectionZ)) {
    throw std::invalid_argument("splat::MakeSunCamera: the sun must be above the horizon (sun_dir.z = " +
                                std::to_string(sun_dir.z()) + ")");
  }
  if (sun_width < main.width || sun_height < main.height) {
    throw std::invalid_argument("splat::MakeSunCamera: the sun image " + std::to_string(sun_width) + "x" +
                                std::to_string(sun_height) + " is smaller than the main image " +
                                std::to_string(main.width) + "x" + std::to_string(main.height));
  }
  Eigen::Matrix3d flatten = Eigen::Matrix3d::Identity();  // I - M
  flatten(0, 2) = -sun_dir.x() / sun_dir.z();
  flatten(1, 2) = -sun_dir.y() / sun_dir.z();
  flatten(2, 2) = 0.0;
  SunCamera sun;
  sun.camera.width = sun_width;
  sun.camera.height = sun_height;
  sun.offset_px = Eigen::Vector2d((sun_width - main.width) / 2.0, (sun_height - main.height) / 2.0);
  sun.camera.W = main.W * flatten;
  sun.camera.b = main.b + sun.offset_px;
  return sun;
}

AffineCamera MakeSunCamera(const AffineCamera& main, const Eigen::Vector3d& sun_dir, int margin_px) {
  if (margin_px < 0) throw std::invalid_argument("splat::MakeSunCamera: negative margin");
  return MakeSunCamera(main, sun_dir, main.width + 2 * margin_px, main.height + 2 * margin_px).camera;
}

}  // namespace satsplat::splat
