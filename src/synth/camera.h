#pragma once
// A physically plausible satellite view: a perspective camera at orbit distance looking at the scene, and the
// RPC fitted to it (what a provider ships).

#include <Eigen/Core>

#include "geo/frame.h"
#include "geo/rpc.h"

namespace satsplat::synth {

// Orbit altitude of WorldView-3 (617 km); the slant range is this over cos(off-nadir).
inline constexpr double kOrbitAltitudeM = 617e3;

struct SatelliteCamera {
  Eigen::Matrix3d R;       // rows: camera x (columns), y (rows), z (forward) axes in the tile frame
  Eigen::Vector3d centre;  // camera position in the tile frame
  double focal_px = 0;     // pixels per unit of normalised image coordinate
  Eigen::Vector2d principal = Eigen::Vector2d::Zero();
  int width = 0, height = 0;

  // Tile frame point -> (col, row), RPC pixel convention (centre of the first pixel at (0, 0)).
  Eigen::Vector2d Project(const Eigen::Vector3d& p) const;
  // Unit direction of the ray through a pixel coordinate (from the camera into the scene).
  Eigen::Vector3d RayDirection(const Eigen::Vector2d& px) const;
};

// A camera seeing `target` from off-nadir angle `off_nadir_deg` and azimuth `view_azimuth_deg` (clockwise
// from north, direction from the target towards the satellite) with ground sampling `gsd_m` at nadir of its
// image axes, image axes turned by `yaw_deg` from east/south. The image is sized to hold the box
// [lo, hi] (tile frame) with `border_px` to spare.
SatelliteCamera MakeSatelliteCamera(const Eigen::Vector3d& target, double off_nadir_deg, double view_azimuth_deg,
                                    double yaw_deg, double gsd_m, const Eigen::Vector3d& lo,
                                    const Eigen::Vector3d& hi, int border_px);

struct RpcFit {
  geo::RpcModel rpc;
  double rms_px = 0, max_px = 0;  // against the camera on a check grid between the fitting samples
};

// Terrain-independent RPC fit over the image's footprint between heights [h_lo, h_hi] (tile frame + frame
// origin, i.e. ellipsoidal): a 3D grid of (lon, lat, h) samples, offsets and scales at the grid's centre and
// half-ranges, and the numerators fitted by least squares with denominators fixed to 1 (a cubic polynomial is
// an RPC00B; a perspective camera over a few hundred metres needs no more: the residual is reported).
RpcFit FitRpc(const SatelliteCamera& cam, const geo::TileFrame& frame, double h_lo, double h_hi);

}  // namespace satsplat::synth
