#pragma once
// Stereo views for the photogrammetry tests: the real JAX_068_001 RPC (tests/data, from rpcm) over its footprint,
// and synthetic pushbroom-like views (a perspective camera at orbit distance, the RPC fitted to it as a provider
// would, synth/camera.h) at chosen incidences over the same box.

#include <random>
#include <string>
#include <vector>

#include "../geo/fixture.h"
#include "geo/affine.h"
#include "geo/frame.h"
#include "io/dataset.h"
#include "photogrammetry/rectify.h"
#include "synth/camera.h"

namespace satsplat::testing {

// The JAX fixture's footprint centre, heights ellipsoidal (h0 = 0), and the box of its footprint over its
// metadata altitude range [-27, 30] m.
struct JaxScene {
  io::SatImage image;
  geo::TileFrame frame;
  geo::Box3 box;
};

inline JaxScene MakeJaxScene() {
  io::SatImage im = JaxFixture();
  Eigen::Vector2d c = Eigen::Vector2d::Zero();
  for (const auto& p : im.footprint_lonlat) c += p / double(im.footprint_lonlat.size());
  geo::TileFrame frame = geo::TileFrame::AtLonLat(c.x(), c.y(), 0.0);
  geo::Box3 box{Eigen::Vector3d::Constant(1e30), Eigen::Vector3d::Constant(-1e30)};
  for (const auto& p : im.footprint_lonlat) {
    const Eigen::Vector3d t = frame.TileFromLonLatH({p.x(), p.y(), 0.0});
    box.min = box.min.cwiseMin(t);
    box.max = box.max.cwiseMax(t);
  }
  box.min.z() = *im.min_alt_m;
  box.max.z() = *im.max_alt_m;
  return {std::move(im), std::move(frame), box};
}

// A synthetic view of `box` (frame with h0 = 0) from off-nadir angle `off_nadir_deg` and azimuth `azimuth_deg`
// (clockwise from grid north, from the target towards the satellite), image axes turned by `yaw_deg`.
inline io::SatImage SyntheticImage(const std::string& name, const geo::TileFrame& frame, const geo::Box3& box,
                                   double off_nadir_deg, double azimuth_deg, double yaw_deg, double gsd_m = 0.5) {
  const Eigen::Vector3d target = 0.5 * (box.min + box.max);
  const synth::SatelliteCamera cam =
      synth::MakeSatelliteCamera(target, off_nadir_deg, azimuth_deg, yaw_deg, gsd_m, box.min, box.max, 16);
  io::SatImage im;
  im.name = name;
  im.width = cam.width;
  im.height = cam.height;
  im.rpc = synth::FitRpc(cam, frame, box.min.z() + frame.origin().z(), box.max.z() + frame.origin().z()).rpc;
  return im;
}

inline photogrammetry::StereoView SyntheticView(const std::string& name, const geo::TileFrame& frame,
                                                const geo::Box3& box, double off_nadir_deg, double azimuth_deg,
                                                double yaw_deg) {
  return photogrammetry::ViewOf(SyntheticImage(name, frame, box, off_nadir_deg, azimuth_deg, yaw_deg));
}

// A 200 m x 200 m box over [0, 40] m, the size of a tile with its margin, in a frame at Jacksonville.
struct SyntheticScene {
  geo::TileFrame frame = geo::TileFrame::AtLonLat(-81.66, 30.35, 0.0);
  geo::Box3 box{Eigen::Vector3d(-100, -100, 0), Eigen::Vector3d(100, 100, 40)};
};

// n random tile-frame points of the box (off the virtual-match grid), reproducible for a seed.
inline std::vector<Eigen::Vector3d> RandomPoints(const geo::Box3& box, int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) {
    out.push_back(box.min + Eigen::Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(box.max - box.min));
  }
  return out;
}

}  // namespace satsplat::testing
