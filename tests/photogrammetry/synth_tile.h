#pragma once
// The tile of a synthetic scene (tests/synth_scene.h) as the photogrammetry steps take it: the dataset's
// images, the scene's tile frame and the box of its AOI over its altitude range, the truth DSM and the RPC biases
// injected by `satsplat synth --rpc-bias-px` (synth_truth.json).

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "geo/affine.h"
#include "geo/frame.h"
#include "io/dataset.h"
#include "io/raster.h"
#include "synth_scene.h"
#include "util/atomic_file.h"

namespace satsplat::testing {

struct SynthTile {
  io::Dataset dataset;
  geo::TileFrame frame;
  geo::Box3 box;
  std::map<std::string, Eigen::Vector2d> rpc_bias_px;  // per image name: the offset added to its RPC
  io::Image truth_dsm;
  std::array<double, 6> truth_gt{};

  // The distance in height from a tile-frame point to the truth DSM: to the range of the truth's cells within
  // `radius` cells of the point's cell (a point on a roof edge matches the roof or the ground beside it). NaN
  // outside the DSM.
  double HeightErrorAt(const Eigen::Vector3d& p_tile, int radius = 1) const {
    const Eigen::Vector3d utm = frame.UtmFromTile(p_tile);
    const int c = int(std::floor((utm.x() - truth_gt[0]) / truth_gt[1]));
    const int r = int(std::floor((utm.y() - truth_gt[3]) / truth_gt[5]));
    if (c < 0 || r < 0 || c >= truth_dsm.width || r >= truth_dsm.height) return std::nan("");
    double lo = 1e300, hi = -1e300;
    for (int rr = std::max(0, r - radius); rr <= std::min(truth_dsm.height - 1, r + radius); ++rr)
      for (int cc = std::max(0, c - radius); cc <= std::min(truth_dsm.width - 1, c + radius); ++cc) {
        lo = std::min(lo, double(truth_dsm.at(0, rr, cc)));
        hi = std::max(hi, double(truth_dsm.at(0, rr, cc)));
      }
    return p_tile.z() < lo ? lo - p_tile.z() : (p_tile.z() > hi ? p_tile.z() - hi : 0.0);
  }
};

inline SynthTile ReadSynthTile(const SynthScene& scene) {
  const auto truth = nlohmann::json::parse(ReadTextFile(scene.dir / "synth_truth.json"));
  const int epsg = truth.at("utm_epsg").get<int>();
  const auto& o = truth.at("tile_origin_utm");
  const Eigen::Vector3d origin(o.at(0).get<double>(), o.at(1).get<double>(), o.at(2).get<double>());
  SynthTile t{
      io::ReadDataset(scene.dir), geo::TileFrame(geo::UtmZone{epsg % 100, epsg < 32700}, origin), {}, {}, {}, {}};
  const double half = truth.at("aoi_m").get<double>() / 2;
  const auto& alt = truth.at("altitude_range_m");
  t.box.min = Eigen::Vector3d(-half, -half, alt.at(0).get<double>() - origin.z());
  t.box.max = Eigen::Vector3d(half, half, alt.at(1).get<double>() - origin.z());
  for (const auto& im : truth.at("images")) {
    t.rpc_bias_px[im.at("name").get<std::string>()] =
        Eigen::Vector2d(im.at("rpc_bias_px").at(0).get<double>(), im.at("rpc_bias_px").at(1).get<double>());
  }
  const io::RasterFile dsm(*t.dataset.truth_dsm);
  t.truth_dsm = dsm.Read();
  t.truth_gt = dsm.georeference()->geotransform;
  return t;
}

}  // namespace satsplat::testing
