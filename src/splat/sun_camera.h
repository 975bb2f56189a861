#pragma once
// The sun as an affine camera (paper eq. sun_camera_Bxy; docs/architecture.md, "Frames, units and conventions"),
// Eigen only. This is the one implementation: src/geo's MakeSunCamera sizes the sun image from a margin factor
// and calls it.
//
// Conventions: tile frame x = east, y = north, z = up. Sun azimuth is measured clockwise from north (0 = north,
// 90 = east), elevation above the horizon, both in degrees. The direction points from the scene TO the sun:
//   sun_dir_in_tile = (sin(az) cos(el), cos(az) cos(el), sin(el)).
// The paper writes the same matrix with (cos phi, sin phi) / tan(theta): its phi is measured counter-clockwise
// from east, phi = 90 deg - azimuth.

#include <Eigen/Core>

#include "splat/camera.h"

namespace satsplat::splat {

Eigen::Vector3d SunDirectionInTile(double azimuth_deg, double elevation_deg);

// Smallest z of the unit sun direction MakeSunCamera accepts: 1e-6 is 0.00006 deg above the horizon, where the
// slide s_xy / s_z reaches 1e6 m per metre of height.
inline constexpr double kMinSunDirectionZ = 1e-6;

// The sun camera and where the main view sits in its image.
struct SunCamera {
  AffineCamera camera;
  Eigen::Vector2d offset_px = Eigen::Vector2d::Zero();  // pixel_sun = pixel_main(flattened point) + offset_px
};

// Sun camera with an image of sun_width x sun_height pixels centred on the main view. Each point slides along the
// sun ray onto z = 0, p -> (I - M) p with M = [[0, 0, s_x / s_z], [0, 0, s_y / s_z], [0, 0, 1]], then the main
// camera projects it: W_sun = W (I - M), b_sun = b + offset_px with
// offset_px = ((sun_width - width) / 2, (sun_height - height) / 2). The sun direction is W_sun's null vector, so
// the generic depth rule of the rasterizer orders surfels front = nearest the sun (ViewDirection points from the
// sun into the scene); the value rendered for shadow tests is the altitude z. A sun image larger than the main
// one holds the shadows cast from outside the view (EOGS renders a 2x footprint). Throws std::invalid_argument
// when the sun is not above the horizon (s_z <= kMinSunDirectionZ) or the sun image is smaller than the main one.
SunCamera MakeSunCamera(const AffineCamera& main, const Eigen::Vector3d& sun_dir_in_tile, int sun_width,
                        int sun_height);

// Shorthand: the sun image is the main image grid grown by margin_px on every side, so b_sun = b + (margin,
// margin) and the size is (width + 2 margin) x (height + 2 margin). Throws std::invalid_argument for a negative
// margin and as above.
AffineCamera MakeSunCamera(const AffineCamera& main, const Eigen::Vector3d& sun_dir_in_tile, int margin_px);

}  // namespace satsplat::splat
