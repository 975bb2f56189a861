#pragma once
// WGS84 ellipsoid constants and the local tangent-plane scale, used for small metric offsets (view angles).
// Map projections go through PROJ (geo/frame.h); nothing here replaces them.

#include <Eigen/Core>

#include <cmath>

namespace satsplat::geo {

inline constexpr double kWgs84SemiMajorM = 6378137.0;
inline constexpr double kWgs84Flattening = 1.0 / 298.257223563;

// Plausible surface heights on the Earth, metres, ellipsoidal or orthometric: the Dead Sea shore (-430 m) and
// Everest's summit (8,849 m), widened by the geoid's undulation (-106 to +85 m) and a margin. A DSM outside them
// is a unit or nodata mistake (feet, millimetres, an unflagged fill value), refused naming the file.
inline constexpr double kMinPlausibleHeightM = -700.0;
inline constexpr double kMaxPlausibleHeightM = 9500.0;
inline bool PlausibleHeight(double h) { return h >= kMinPlausibleHeightM && h <= kMaxPlausibleHeightM; }

// Metres per degree of longitude and of latitude at a geodetic latitude and ellipsoidal height.
inline Eigen::Vector2d MetresPerDegree(double lat_deg, double height_m) {
  const double e2 = kWgs84Flattening * (2.0 - kWgs84Flattening);
  const double phi = lat_deg * M_PI / 180.0;
  const double s = std::sin(phi);
  const double w = std::sqrt(1.0 - e2 * s * s);
  const double n = kWgs84SemiMajorM / w;                  // prime vertical radius of curvature
  const double m = kWgs84SemiMajorM * (1.0 - e2) / (w * w * w);  // meridional radius of curvature
  return {(n + height_m) * std::cos(phi) * M_PI / 180.0, (m + height_m) * M_PI / 180.0};
}

}  // namespace satsplat::geo
