#pragma once
// The views a user asks `satsplat render` for: the paper's novel camera (eq. generate_camera; geo::NovelCamera)
// extended to the nadir limit, orbits around the target and zoom sequences.

#include <Eigen/Core>
#include <vector>

#include "splat/camera.h"

namespace satsplat::render {

// Ground sampling distance of a view at zoom 1, metres per pixel: 0.5 m, the DFC2019 truth DSM's grid and the
// coarse end of the paper's sources (WorldView-3, 0.3-0.5 m). The novel camera's scene scale is 1 / this
// (paper eq. affine_merge: W = s sigma [u; v], sigma = pixels per metre of the sources).
inline constexpr double kDefaultViewGsdM = 0.5;

// One novel view: azimuth of the camera's look direction (clockwise from grid north; 0 = a camera south of the
// target looking north), elevation above the horizon in (0, 90] and zoom s > 0 (degrees; paper eq.
// generate_camera).
struct ViewAngles {
  double azimuth_deg = 0;
  double elevation_deg = 90;
  double zoom = 1;
};

// Throws satsplat::Error naming the bad value: elevation outside (0, 90], zoom <= 0 or not finite, azimuth not
// finite.
void CheckViewAngles(const ViewAngles& v);

// The novel camera of geo::NovelCamera (target in the middle of a width x height image, W = zoom / gsd [u; v]),
// and at elevation 90 its limit: f x up vanishes at nadir, but u = (f x up) / |f x up| = (cos p, -sin p, 0) for
// every elevation below 90, so the nadir camera keeps that u and v = u x f = (-sin p, -cos p, 0). At azimuth 0
// it is the north-up ortho camera W = [1 0 0; 0 -1 0] / gsd of the DSM export.
splat::AffineCamera ViewCamera(const Eigen::Vector3d& target_tile, const ViewAngles& view, double gsd_m, int width,
                               int height);

// `count` views around the target at one elevation and zoom, azimuth_k = start + 360 k / count (count >= 1).
std::vector<ViewAngles> OrbitViews(int count, double elevation_deg, double zoom, double start_azimuth_deg = 0);

// `steps` views at the view's angles with zoom growing geometrically from 1 to view.zoom:
// zoom_k = view.zoom^(k / (steps - 1)), k = 0 .. steps - 1 (steps >= 2; the paper's zoomed views, zoom 4-6).
std::vector<ViewAngles> ZoomSteps(const ViewAngles& view, int steps);

}  // namespace satsplat::render
