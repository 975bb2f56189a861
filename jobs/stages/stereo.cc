// The stereo stage (paper, "Photogrammetric initialization"): the initial DSM of the tile from its images alone,
// over the tile grown by stereo.margin_m, with the RPC corrections of the bias adjustment; the views stage then
// fits its cameras to the corrected RPCs and reads this DSM as it would a user's. With initialise.method = dsm
// (or auto and an initialise.dsm) the stage has nothing to do.

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <tuple>

#include "jobs/stages/registry.h"
#include "photogrammetry/coverage.h"
#include "photogrammetry/stereo_area.h"
#include "util/error.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;

namespace {

constexpr const char* kDsm = "stereo/dsm.tif";
constexpr const char* kReport = "stereo/report.json";
constexpr const char* kCorrections = "stereo/rpc_corrections.json";
// The fewest images that must see each cell of an area taken from the images' coverage (a stereo pair).
constexpr int kMinCoverageImages = 2;

class StereoStage : public Stage {
 public:
  std::string name() const override { return "stereo"; }
  StageIo io(const JobContext& ctx) const override {
    StageIo io;
    if (!ctx.config().initialise.UsesStereo()) return io;
    const photogrammetry::StereoFiles f = photogrammetry::StereoFilesFor(kDsm, kReport);
    io.outputs = {f.dsm.string(), f.count.string(), f.quicklook.string(), f.report.string(), kCorrections};
    return io;
  }
  std::vector<std::string> option_keys() const override {
    return {"initialise.method", "initialise.dsm", "stereo."};
  }
  void Ready(JobContext& ctx) override {
    if (ctx.config().initialise.UsesStereo()) {
      ctx.init_dsm = ctx.Out(kDsm);
      ctx.rpc_corrections = ctx.Out(kCorrections);
    }
  }
  StageStatus Run(JobContext& ctx) override;
};

StageStatus StereoStage::Run(JobContext& ctx) {
  const JobConfig& cfg = ctx.config();
  if (!cfg.initialise.UsesStereo()) return StageStatus::kDone;
  const io::Dataset ds = io::ReadDataset(ctx.options.dataset);
  std::vector<io::SatImage> images;
  for (const auto& im : ds.images) {
    const auto& only = ctx.options.images;
    if (!only.empty() && std::find(only.begin(), only.end(), im.name) == only.end()) continue;
    if (ds.IsHeldOut(im.name)) continue;  // a held-out image informs nothing, the initial DSM included
    io::RequireImageFile(im);
    images.push_back(im);
  }
  if (images.size() < 2) {
    FailFile(ctx.options.dataset.string(), "has {} image(s) for the tile; stereo needs at least 2", images.size());
  }
  photogrammetry::StereoArea area;
  if (ctx.options.tile_epsg != 0) {
    const auto zone = geo::UtmZoneOfEpsg(ctx.options.tile_epsg);
    if (!zone) Fail("EPSG:{} is not a UTM zone (326zz or 327zz)", ctx.options.tile_epsg);
    area.zone = *zone;
  } else {
    double lon = 0, lat = 0;
    for (const auto& im : images) lon += im.rpc.lon_offset, lat += im.rpc.lat_offset;
    area.zone = geo::UtmZoneOf(lon / double(images.size()), lat / double(images.size()));
  }
  const StereoConfig& s = cfg.stereo;
  if (s.heights_lo_m != 0 || s.heights_hi_m != 0) {
    area.lo = s.heights_lo_m, area.hi = s.heights_hi_m;
  } else if (ctx.options.heights) {
    area.lo = ctx.options.heights->first, area.hi = ctx.options.heights->second;
  } else {
    std::tie(area.lo, area.hi) =
        photogrammetry::DefaultStereoHeights(images, "stereo.heights_lo_m / stereo.heights_hi_m");
  }
  const double g = s.gsd_m;
  if (const auto& t = ctx.options.tile_utm) {
    // The tile and its margin, outwards to whole cells.
    area.area = {std::floor((t->e0 - s.margin_m) / g) * g, std::floor((t->n0 - s.margin_m) / g) * g,
                 std::ceil((t->e1 + s.margin_m) / g) * g, std::ceil((t->n1 + s.margin_m) / g) * g};
  } else {
    const auto common = photogrammetry::CommonCoverage(images, area.zone, area.lo, area.hi, kMinCoverageImages, g);
    if (!common) {
      FailFile(ctx.options.dataset.string(), "no area is seen by {} images at every height of {:.0f}..{:.0f} m",
               kMinCoverageImages, area.lo, area.hi);
    }
    area.area = *common;
    spdlog::info("stereo: the tile is the area {} or more images see: E {:.1f}..{:.1f}, N {:.1f}..{:.1f}",
                 kMinCoverageImages, common->e0, common->e1, common->n0, common->n1);
  }
  photogrammetry::StereoOptions o;
  o.pairs.max_pairs = s.max_pairs;
  o.pairs.min_intersection_deg = s.min_intersection_deg;
  o.pairs.max_intersection_deg = s.max_intersection_deg;
  o.adjust_biases = s.adjust_biases;
  o.bias.refine_loss_scale_px = s.bias_cauchy_px;
  o.fusion.gsd_m = g;
  const photogrammetry::StereoDsm dsm = photogrammetry::RunStereoOverArea(images, area, o);
  photogrammetry::WriteStereoDsm(dsm, photogrammetry::StereoFilesFor(ctx.Out(kDsm), ctx.Out(kReport)));
  // Without the adjustment the corrections are the identity (every later step reads the same file).
  photogrammetry::ImageCorrections corrections = dsm.result.bias.corrections;
  if (corrections.images.empty()) {
    for (const auto& im : images) corrections.images.push_back({im.name});
  }
  corrections.Write(ctx.Out(kCorrections));
  spdlog::info("stereo: {} pair{}, completeness {:.1f} % before filling, {:.1f} s", dsm.result.pairs.size(),
               dsm.result.pairs.size() == 1 ? "" : "s", 100.0 * dsm.result.dsm.stats.completeness, dsm.seconds);
  return StageStatus::kDone;
}

}  // namespace

std::unique_ptr<Stage> MakeStereoStage() { return std::make_unique<StereoStage>(); }

}  // namespace satsplat::jobs
