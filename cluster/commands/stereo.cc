// satsplat stereo DATASET --out DSM.tif --aoi E0,N0,E1,N1 [--epsg N] [--gsd 0.5] [--heights LO,HI]
//                 [--max-pairs N] [--json R.json]

#include "photogrammetry/stereo.h"
#include "tiling/plan.h"

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands/commands.h"
#include "commands/stereo_command.h"
#include "geo/frame.h"
#include "io/dataset.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/timer.h"

namespace satsplat::cli {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Without --heights or the images' min/max altitude metadata: the RPC height offset +- the plan's default
// (tiling::kDefaultHeightHalfRangeM), as `satsplat plan` does.
constexpr double kDefaultHalfHeightRangeM = tiling::kDefaultHeightHalfRangeM;

std::vector<double> ParseNumbers(const std::string& text, std::size_t n, const char* option) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    try {
      std::size_t used = 0;
      v.push_back(std::stod(item, &used));
      if (used != item.size()) throw std::invalid_argument(item);
    } catch (const std::exception&) {
      Fail("{} expects {} comma-separated numbers, got '{}'", option, n, text);
    }
  }
  if (v.size() != n) Fail("{} expects {} comma-separated numbers, got '{}'", option, n, text);
  return v;
}

}  // namespace

StereoSummary RunStereoCommand(const StereoArgs& args) {
  const StereoArgs* a = &args;
  Timer timer;
  const std::vector<double> aoi = ParseNumbers(a->aoi, 4, "--aoi");
  if (!(aoi[2] > aoi[0] && aoi[3] > aoi[1])) Fail("--aoi must be E0,N0,E1,N1 with E0 < E1 and N0 < N1");
  const io::Dataset ds = io::ReadDataset(a->dataset);
  if (ds.images.size() < 2) FailFile(a->dataset, "holds {} image(s); stereo needs at least 2", ds.images.size());
  for (const auto& im : ds.images) {
    if (im.image_path.empty()) FailFile(im.metadata_path.string(), "has no image file beside it");
  }
  geo::UtmZone zone;
  if (a->epsg > 0) {
    const std::optional<geo::UtmZone> utm = geo::UtmZoneOfEpsg(a->epsg);
    if (!utm) Fail("--epsg {} is not a UTM zone (326zz or 327zz)", a->epsg);
    zone = *utm;
  } else {
    zone = geo::UtmZoneOf(ds.images.front().rpc.lon_offset, ds.images.front().rpc.lat_offset);
  }
  double lo = 0, hi = 0;
  if (!a->heights.empty()) {
    const auto h = ParseNumbers(a->heights, 2, "--heights");
    lo = h[0], hi = h[1];
  } else {
    lo = 1e300, hi = -1e300;
    for (const auto& im : ds.images) {
      if (im.min_alt_m && im.max_alt_m) lo = std::min(lo, *im.min_alt_m), hi = std::max(hi, *im.max_alt_m);
    }
    if (lo > hi) {
      const double h0 = ds.images.front().rpc.alt_offset;
      lo = h0 - kDefaultHalfHeightRangeM, hi = h0 + kDefaultHalfHeightRangeM;
      spdlog::warn("stereo: no height range in the metadata; using the RPC height offset +- {} m (--heights)",
                   kDefaultHalfHeightRangeM);
    }
  }
  if (!(hi > lo)) Fail("--heights must be LO,HI with LO < HI");
  const Eigen::Vector3d origin(std::round(0.5 * (aoi[0] + aoi[2])), std::round(0.5 * (aoi[1] + aoi[3])),
                               std::round(lo));
  const geo::TileFrame frame(zone, origin);
  geo::Box3 box;
  box.min = Eigen::Vector3d(aoi[0] - origin.x(), aoi[1] - origin.y(), lo - origin.z());
  box.max = Eigen::Vector3d(aoi[2] - origin.x(), aoi[3] - origin.y(), hi - origin.z());
  photogrammetry::StereoOptions o;
  o.pairs.max_pairs = a->max_pairs;
  o.fusion.gsd_m = a->gsd;
  const photogrammetry::StereoResult r = photogrammetry::RunStereo(ds.images, frame, box, o);
  const fs::path out = a->out;
  if (out.has_parent_path()) fs::create_directories(out.parent_path());
  const fs::path count = out.parent_path() / (out.stem().string() + "_count.tif");
  photogrammetry::WriteFusedDsm(r.dsm, frame, out, count);
  json pairs = json::array();
  for (const auto& p : r.pairs) {
    pairs.push_back({{"left", p.left},
                     {"right", p.right},
                     {"intersection_angle_deg", p.intersection_angle_deg},
                     {"pieces", p.pieces},
                     {"matched_fraction", p.valid_fraction},
                     {"points", p.points},
                     {"rejected_points", p.rejected}});
  }
  const json report = {{"format", "satsplat-stereo-report"},
                       {"version", 1},
                       {"dsm", out.string()},
                       {"count", count.string()},
                       {"utm_epsg", zone.Epsg()},
                       {"aoi", aoi},
                       {"heights", {lo, hi}},
                       {"tie_point_tracks", r.tie_points.tracks.size()},
                       {"bias_rms_before_px", r.bias.rms_before_px},
                       {"bias_rms_after_px", r.bias.rms_after_px},
                       {"pairs", pairs},
                       {"completeness", r.dsm.stats.completeness},
                       {"seconds", timer.Seconds()}};
  if (!a->json.empty()) {
    if (fs::path(a->json).has_parent_path()) fs::create_directories(fs::path(a->json).parent_path());
    WriteTextAtomically(a->json, report.dump(2) + "\n");
  }
  std::cout << fmt::format("stereo: {} pairs, completeness {:.1f} % before filling; DSM {}, count {} ({:.1f} s)\n",
                           r.pairs.size(), 100.0 * r.dsm.stats.completeness, out.string(), count.string(),
                           timer.Seconds());
  return {r.dsm.stats.completeness, int(r.pairs.size())};
}

void RegisterStereoCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("stereo", "A DSM from the images alone (tie points, bias adjustment, SGM)");
  auto a = std::make_shared<StereoArgs>();
  cmd->add_option("DATASET", a->dataset, "Dataset folder (DFC2019, Sat-NeRF or GeoTIFF+RPC)")->required();
  cmd->add_option("--out", a->out, "Output DSM GeoTIFF (a _count.tif of agreeing pairs per cell beside it)")
      ->required();
  cmd->add_option("--aoi", a->aoi, "Area E0,N0,E1,N1 in UTM metres")->required();
  cmd->add_option("--epsg", a->epsg, "UTM EPSG code of --aoi (default: the zone of the images' centre)");
  cmd->add_option("--gsd", a->gsd, "DSM cell, metres")->default_val(0.5);
  cmd->add_option("--heights", a->heights, "Ellipsoidal height range LO,HI, metres (default: the metadata's)");
  cmd->add_option("--max-pairs", a->max_pairs, "Stereo pairs at most")
      ->default_val(photogrammetry::kDefaultMaxPairs);
  cmd->add_option("--json", a->json, "Report (pairs, angles, bias adjustment, matched fractions, times)");
  cmd->callback([a] { RunStereoCommand(*a); });
}

}  // namespace satsplat::cli
