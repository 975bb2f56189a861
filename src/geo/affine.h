#pragma once
// Affine cameras (splat::AffineCamera: pixel = W p + b with p in the tile frame, metres, and the pixel in the
// RPC convention of geo/rpc.h) fitted to an RPC over a box of the tile frame (paper, "Affine camera model
// fitting"), and the novel cameras of the refinement.

#include <Eigen/Core>

#include "splat/camera.h"

namespace satsplat::geo {

struct RpcModel;
class TileFrame;

// Axis-aligned box in the tile frame.
struct Box3 {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
};

struct AffineFitOptions {
  // Grid samples per axis over the box; 11 x 11 x 5 points resolve the RPC's curvature over a tile.
  int samples_xy = 11;
  int samples_z = 5;
};

struct AffineFit {
  splat::AffineCamera camera;
  double rms_px = 0;  // residual against the RPC over the fitting grid
  double max_px = 0;
};

// Least-squares affine camera over `box` from RPC projections of a 3D grid; width/height are copied through.
AffineFit FitAffineCamera(const RpcModel& rpc, const TileFrame& frame, const Box3& box, int width, int height,
                          const AffineFitOptions& options = {});

// Novel camera of the paper (eq. generate_camera, direct_f, affine_merge): viewing vector
// f = (-cos t sin p, -cos t cos p, sin t) for elevation t and azimuth p, up = (0, 0, -1), u = f x up / |f x up|,
// v = u x f (the paper's f x u mirrors the image; see affine.cc), W = zoom * scene_scale * [u; v],
// b = -W target. f points from the scene towards the camera, so the camera looks towards azimuth p (clockwise
// from north): p = 0 is a camera south of the target looking north. satsplat adds the image centre
// ((width - 1) / 2, (height - 1) / 2) to b so that the target lands in the middle of a width x height image.
// scene_scale is in pixels per metre (1 / GSD of the source images). Elevation must be below 90 deg (f x up
// vanishes at nadir); the paper samples it in [5, 86] deg.
splat::AffineCamera NovelCamera(const Eigen::Vector3d& target_tile, double azimuth_deg, double elevation_deg,
                                double zoom, double scene_scale_px_per_m, int width, int height);

}  // namespace satsplat::geo
