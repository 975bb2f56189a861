#pragma once
// The sun: its direction from metadata angles, the sun camera of the paper (eq. sun_camera_Bxy), and the solar
// position from UTC time and location (ERFA).
//
// Angle convention: azimuth clockwise from north (0 = north, 90 = east), as satellite metadata (MEANSUNAZ) and
// Sat-NeRF's `sun_azimuth` give it; elevation above the horizon. In the tile frame (x east, y north, z up) the
// unit vector towards the sun is s = (sin az cos el, cos az cos el, sin el). The paper's matrix uses an angle
// phi measured from the x axis counter-clockwise (its cos phi multiplies the x row): phi = 90 deg - az.

#include <Eigen/Core>

#include "geo/affine.h"
#include "util/time.h"

namespace satsplat::geo {

// Unit vector towards the sun in a local east-north-up frame.
Eigen::Vector3d SunDirection(double azimuth_deg, double elevation_deg);

// Inverse of SunDirection: (azimuth clockwise from north, elevation), degrees.
Eigen::Vector2d SunAnglesFromDirection(const Eigen::Vector3d& towards_sun);

struct SunCameraOptions {
  // The sun view covers `margin_factor` times the main view in each axis, centred on it, so that shadows cast by
  // surfaces outside the view still reach it (EOGS renders twice the footprint).
  double margin_factor = 2.0;
};

// Sun camera (paper eq. sun_camera_Bxy): each point slides along the sun ray onto z = 0, p -> (I - M) p with
// M = [[0, 0, s_x / s_z], [0, 0, s_y / s_z], [0, 0, 1]], then the main camera projects it:
// W_sun = W (I - M). s_x / s_z = sin(az) / tan(el) = cos(phi) / tan(el) with the paper's phi = 90 deg - az.
// The sun camera's image grid is the main one's, shifted so the main view sits at the centre of a grid
// margin_factor times larger: pixel_sun = pixel_main_of_flattened_point + offset. Its null direction is the sun
// ray, so its viewing direction (AffineCamera::ViewDirection) points from the sun into the scene; the value
// rendered for shadow tests is the altitude z.
struct SunCamera {
  AffineCamera camera;
  Eigen::Vector2d offset_px = Eigen::Vector2d::Zero();  // pixel_sun = pixel_main(flattened) + offset
};
SunCamera MakeSunCamera(const AffineCamera& main, const Eigen::Vector3d& sun_dir_in_tile,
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
