#pragma once
// The sun: its direction from metadata angles, the sun camera of the paper (eq. sun_camera_Bxy) sized by a
// margin factor (the maths is splat/sun_camera.h), and the solar position from UTC time and location (ERFA).
//
// Angle convention: azimuth clockwise from north (0 = north, 90 = east), as satellite metadata (MEANSUNAZ) and
// Sat-NeRF's `sun_azimuth` give it; elevation above the horizon. In the tile frame (x east, y north, z up) the
// unit vector towards the sun is s = (sin az cos el, cos az cos el, sin el). The paper's matrix uses an angle
// phi measured from the x axis counter-clockwise (its cos phi multiplies the x row): phi = 90 deg - az.

#include <Eigen/Core>

#include "splat/camera.h"
#include "splat/sun_camera.h"
#include "util/time.h"

namespace satsplat::geo {

// Unit vector towards the sun in a local east-north-up frame (splat::SunDirectionInTile, the one formula).
Eigen::Vector3d SunDirection(double azimuth_deg, double elevation_deg);

// Inverse of SunDirection: (azimuth clockwise from north, elevation), degrees.
Eigen::Vector2d SunAnglesFromDirection(const Eigen::Vector3d& towards_sun);

struct SunCameraOptions {
  // The sun view covers `margin_factor` times the main view in each axis, centred on it, so that shadows cast by
  // surfaces outside the view still reach it (EOGS renders twice the footprint).
  double margin_factor = 2.0;
};

// The sun camera (paper eq. sun_camera_Bxy) of splat::MakeSunCamera, which holds the maths (W_sun = W (I - M),
// the offset of the main view in the sun image), with a sun image of ceil(margin_factor width) x
// ceil(margin_factor height) pixels. Throws satsplat::Error when the sun is not above the horizon or the margin
// factor is below 1.
splat::SunCamera MakeSunCamera(const splat::AffineCamera& main, const Eigen::Vector3d& sun_dir_in_tile,
                               const SunCameraOptions& options = {});

struct SolarPosition {
  double azimuth_deg = 0;    // clockwise from true north
  double elevation_deg = 0;  // topocentric-geometric, no refraction
  double zenith_deg() const { return 90.0 - elevation_deg; }
};

// Apparent solar position for an observer (geodetic lon, lat in degrees, height in metres) at a UTC time,
// through ERFA: Earth's heliocentric position (eraEpv00), annual aberration, IAU 2006/2000A bias-precession-
// nutation, Greenwich apparent sidereal time, then the local horizon. UT1 = UTC + dut1_s (|dut1| < 0.9 s;
// 0 changes the angles by < 0.004 deg). Neither refraction nor the 0.0024 deg diurnal parallax is applied.
SolarPosition ComputeSolarPosition(const UtcTime& utc, double lon_deg, double lat_deg, double height_m = 0,
                                   double dut1_s = 0);

}  // namespace satsplat::geo
