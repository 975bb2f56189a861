#include "photogrammetry/stereo_area.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "io/quicklook.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/memory.h"
#include "util/timer.h"

namespace satsplat::photogrammetry {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// An area edge counts as on the DSM grid within this fraction of a cell (decimal AOIs from the command line).
constexpr double kGridSlackCells = 1e-6;

bool OnGrid(double v, double gsd) {
  const double cells = v / gsd;
  return std::abs(cells - std::round(cells)) < kGridSlackCells * std::max(1.0, std::abs(cells));
}

}  // namespace

std::pair<double, double> DefaultStereoHeights(const std::vector<io::SatImage>& images,
                                               const std::string& how_to_set) {
  const io::HeightRange h = io::HeightRangeOf(images);
  if (!h.from_metadata) {
    spdlog::warn(
        "stereo: no height range in the metadata; using {:.0f}..{:.0f} m, the RPC height offset +- {} m ({})",
        h.lo, h.hi, io::kDefaultHeightHalfRangeM, how_to_set);
  }
  return {h.lo, h.hi};
}

StereoDsm RunStereoOverArea(const std::vector<io::SatImage>& images, const StereoArea& area,
                            const StereoOptions& options) {
  const geo::UtmBox& a = area.area;
  if (!(a.e0 < a.e1 && a.n0 < a.n1)) Fail("the stereo area E {}..{}, N {}..{} is empty", a.e0, a.e1, a.n0, a.n1);
  const double gsd = options.fusion.gsd_m;
  for (double v : {a.e0, a.n0, a.e1, a.n1}) {
    if (!OnGrid(v, gsd)) {
      Fail("the stereo area E {}..{}, N {}..{} is not on the {} m DSM grid (edges on multiples of the cell)", a.e0,
           a.e1, a.n0, a.n1, gsd);
    }
  }
  if (!(area.hi > area.lo)) Fail("the stereo height range {}..{} m is empty", area.lo, area.hi);
  // The fused grid and its per-pair layers: a bound on the area before any of it is allocated.
  constexpr double kFloatsPerCell = 8;
  const double cells = std::round((a.e1 - a.e0) / gsd) * std::round((a.n1 - a.n0) / gsd);
  CheckAllocation(fmt::format("stereo area E {}..{}, N {}..{}", a.e0, a.e1, a.n0, a.n1),
                  cells * kFloatsPerCell * sizeof(float),
                  fmt::format("its DSM grid of {:.0f} cells at {} m", cells, gsd));
  Timer timer;
  const Eigen::Vector3d origin(std::round(0.5 * (a.e0 + a.e1)), std::round(0.5 * (a.n0 + a.n1)),
                               std::round(area.lo));
  StereoDsm out{area, geo::TileFrame(area.zone, origin), {}, 0};
  geo::Box3 box;
  box.min = Eigen::Vector3d(a.e0 - origin.x(), a.n0 - origin.y(), area.lo - origin.z());
  box.max = Eigen::Vector3d(a.e1 - origin.x(), a.n1 - origin.y(), area.hi - origin.z());
  out.result = RunStereo(images, out.frame, box, options);
  out.seconds = timer.Seconds();
  return out;
}

StereoFiles StereoFilesFor(const fs::path& dsm, const fs::path& report) {
  const fs::path dir = dsm.parent_path();
  const std::string stem = dsm.stem().string();
  return {dsm, dir / (stem + "_count.tif"), dir / (stem + ".png"), report};
}

void WriteStereoDsm(const StereoDsm& dsm, const StereoFiles& files) {
  for (const fs::path& p : {files.dsm, files.report}) {
    if (!p.empty() && p.has_parent_path()) fs::create_directories(p.parent_path());
  }
  const StereoResult& r = dsm.result;
  WriteFusedDsm(r.dsm, dsm.frame, files.dsm, files.count);
  // The quicklook: shaded relief of the heights (filled cells included), no data black, with its legend.
  const DsmGrid& g = r.dsm.grid;
  std::vector<float> heights(std::size_t(g.dsm.width) * std::size_t(g.dsm.height), NAN);
  for (int row = 0; row < g.dsm.height; ++row)
    for (int col = 0; col < g.dsm.width; ++col) {
      if (g.Valid(row, col)) heights[std::size_t(row) * g.dsm.width + col] = g.dsm.at(0, row, col);
    }
  io::WritePng(files.quicklook, io::HeightQuicklook(heights, g.dsm.width, g.dsm.height, g.gsd, g.gsd));
  if (files.report.empty()) return;
  json pairs = json::array();
  for (const auto& p : r.pairs) {
    pairs.push_back({{"left", p.left},
                     {"right", p.right},
                     {"intersection_angle_deg", p.intersection_angle_deg},
                     {"pieces", p.pieces},
                     {"matched_fraction", p.valid_fraction},
                     {"points", p.points},
                     {"rejected_points", p.rejected},
                     {"seconds", p.seconds}});
  }
  json steps = json::object();
  for (const auto& [name, seconds] : r.step_seconds) steps[name] = seconds;
  const FusionStats& s = r.dsm.stats;
  const geo::UtmBox& a = dsm.area.area;
  const json report = {{"format", "satsplat-stereo-report"},
                       {"version", kStereoReportVersion},
                       {"dsm", files.dsm.string()},
                       {"count", files.count.string()},
                       {"quicklook", files.quicklook.string()},
                       {"utm_epsg", dsm.area.zone.Epsg()},
                       {"aoi", {a.e0, a.n0, a.e1, a.n1}},
                       {"gsd_m", g.gsd},
                       {"heights", {dsm.area.lo, dsm.area.hi}},
                       {"tie_point_tracks", r.tie_points.tracks.size()},
                       {"bias_rms_before_px", r.bias.rms_before_px},
                       {"bias_rms_after_px", r.bias.rms_after_px},
                       {"pairs", pairs},
                       {"completeness", s.completeness},
                       {"cells", s.cells},
                       {"small_hole_cells", s.small_hole_cells},
                       {"large_hole_cells", s.large_hole_cells},
                       {"unfilled_cells", s.unfilled_cells},
                       {"warnings", r.dsm.warnings},
                       {"step_seconds", steps},
                       {"seconds", dsm.seconds}};
  WriteTextAtomically(files.report, report.dump(2) + "\n");
}

}  // namespace satsplat::photogrammetry
