#pragma once
// The sun as an affine "camera" (paper eq. sun_camera_Bxy; ARCHITECTURE.md section 3), for tests and tools that
// have no src/geo: Eigen only. src/geo builds the production sun camera; the image formation takes any camera.
//
// Conventions: tile frame x = east, y = north, z = up. Sun azimuth is measured clockwise from north (0 = north,
// 90 = east), elevation above the horizon, both in degrees. The direction points from the scene TO the sun:
//   sun_dir_in_tile = (sin(az) cos(el), cos(az) cos(el), sin(el)).
// The paper writes the same matrix with (cos phi, sin phi) / tan(theta): its phi is measured counter-clockwise
// from east, phi = 90 deg - azimuth.

#include <Eigen/Core>

#include "splat/surfels.h"

namespace satsplat::splat {

Eigen::Vector3d SunDirectionInTile(double azimuth_deg, double elevation_deg);

// W_sun = W (I - sun_dir e_z^T / sun_dir.z): slide each point along the sun ray onto z = 0, then project with the
// main camera. The sun direction is W_sun's null vector, so the generic depth rule of the rasterizer orders
// surfels front = nearest the sun. The sun image is the main image grid grown by margin_px on every side:
// b_sun = b + (margin, margin), size (width + 2 margin) x (height + 2 margin), so shadows cast from outside the
// view exist (EOGS renders a 2x footprint).
AffineCamera MakeSunCamera(const AffineCamera& main, const Eigen::Vector3d& sun_dir_in_tile, int margin_px);

}  // namespace satsplat::splat
