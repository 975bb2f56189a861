// satsplat stereo DATASET --out DSM.tif [--aoi E0,N0,E1,N1] [--epsg N] [--gsd 0.5] [--heights LO,HI]
//                 [--max-pairs N] [--json R.json]

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <memory>
#include <tuple>

#include "commands/commands.h"
#include "commands/parse.h"
#include "geo/frame.h"
#include "io/dataset.h"
#include "photogrammetry/coverage.h"
#include "photogrammetry/stereo_area.h"
#include "util/error.h"

namespace satsplat::cli {
namespace fs = std::filesystem;

namespace {

// The fewest images that must see a cell of the area that stereo takes from the images' footprints.
constexpr int kMinStereoImages = 2;

struct StereoArgs {
  std::string dataset, out, aoi, heights, json;  // aoi "E0,N0,E1,N1", heights "LO,HI" ("" = the metadata's)
  int epsg = 0;                                  // 0: the zone of the images' centre
  int max_pairs = photogrammetry::kDefaultMaxPairs;
  double gsd = photogrammetry::kFusionGsdM;
  double bias_cauchy_px = photogrammetry::kBiasRefineCauchyScalePx;
};

struct StereoSummary {
  double completeness = 0;  // measured cells before filling
  int pairs = 0;
};

// Writes the DSM, its count layer, quicklook and report; prints one summary line.
StereoSummary RunStereoCommand(const StereoArgs& args) {
  const StereoArgs* a = &args;
  if (!(a->gsd > 0)) Fail("--gsd must be positive (got {})", a->gsd);
  const io::Dataset ds = io::ReadDataset(a->dataset);
  if (ds.images.size() < 2) FailFile(a->dataset, "holds {} image(s); stereo needs at least 2", ds.images.size());
  for (const auto& im : ds.images) {
    if (im.image_path.empty()) FailFile(im.metadata_path.string(), "has no image file beside it");
  }
  photogrammetry::StereoArea area;
  if (a->epsg > 0) {
    const std::optional<geo::UtmZone> utm = geo::UtmZoneOfEpsg(a->epsg);
    if (!utm) Fail("--epsg {} is not a UTM zone (326zz or 327zz)", a->epsg);
    area.zone = *utm;
  } else {
    area.zone = geo::UtmZoneOf(ds.images.front().rpc.lon_offset, ds.images.front().rpc.lat_offset);
  }
  if (!a->heights.empty()) {
    const auto h = ParseNumbers(a->heights, 2, "--heights");
    area.lo = h[0], area.hi = h[1];
    if (!(area.hi > area.lo)) Fail("--heights must be LO,HI with LO < HI");
  } else {
    std::tie(area.lo, area.hi) = photogrammetry::DefaultStereoHeights(ds.images, "--heights");
  }
  if (!a->aoi.empty()) {
    const std::vector<double> aoi = ParseNumbers(a->aoi, 4, "--aoi");
    if (!(aoi[2] > aoi[0] && aoi[3] > aoi[1])) Fail("--aoi must be E0,N0,E1,N1 with E0 < E1 and N0 < N1");
    // Outwards to whole cells, so that the DSM covers the area asked for on the grid of eval and mosaic.
    area.area = {std::floor(aoi[0] / a->gsd) * a->gsd, std::floor(aoi[1] / a->gsd) * a->gsd,
                 std::ceil(aoi[2] / a->gsd) * a->gsd, std::ceil(aoi[3] / a->gsd) * a->gsd};
  } else {
    const auto common =
        photogrammetry::CommonCoverage(ds.images, area.zone, area.lo, area.hi, kMinStereoImages, a->gsd);
    if (!common) {
      FailFile(a->dataset, "no area is seen by {} images at every height of {:.0f}..{:.0f} m; pass --aoi",
               kMinStereoImages, area.lo, area.hi);
    }
    area.area = *common;
    spdlog::info("stereo: the area that {} or more images see, E {:.1f}..{:.1f} N {:.1f}..{:.1f} (EPSG:{})",
                 kMinStereoImages, area.area.e0, area.area.e1, area.area.n0, area.area.n1, area.zone.Epsg());
  }
  photogrammetry::StereoOptions o;
  o.pairs.max_pairs = a->max_pairs;
  o.bias.refine_loss_scale_px = a->bias_cauchy_px;
  o.fusion.gsd_m = a->gsd;
  const photogrammetry::StereoDsm dsm = photogrammetry::RunStereoOverArea(ds.images, area, o);
  const fs::path out = a->out;
  const fs::path report =
      a->json.empty() ? out.parent_path() / (out.stem().string() + "_report.json") : fs::path(a->json);
  const photogrammetry::StereoFiles files = photogrammetry::StereoFilesFor(out, report);
  photogrammetry::WriteStereoDsm(dsm, files);
  const auto& r = dsm.result;
  std::cout << fmt::format(
      "stereo: {} pair{}, completeness {:.1f} % before filling; DSM {}, count {}, report {} "
      "({:.1f} s)\n",
      r.pairs.size(), r.pairs.size() == 1 ? "" : "s", 100.0 * r.dsm.stats.completeness, out.string(),
      files.count.string(), files.report.string(), dsm.seconds);
  return {r.dsm.stats.completeness, int(r.pairs.size())};
}
}  // namespace

void RegisterStereoCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("stereo", "A DSM from the images alone (tie points, bias adjustment, SGM)");
  auto a = std::make_shared<StereoArgs>();
  cmd->add_option("DATASET", a->dataset, "Dataset folder (DFC2019, Sat-NeRF or GeoTIFF+RPC)")->required();
  cmd->add_option("--out", a->out, "Output DSM GeoTIFF (a _count.tif of agreeing pairs per cell beside it)")
      ->required();
  cmd->add_option("--aoi", a->aoi,
                  "Area E0,N0,E1,N1 in UTM metres, outwards to whole cells (default: the largest area on the grid "
                  "that 2 or more images see at every height)");
  cmd->add_option("--epsg", a->epsg, "UTM EPSG code of --aoi (default: the zone of the images' centre)");
  cmd->add_option("--gsd", a->gsd, "DSM cell, metres")->default_val(0.5);
  cmd->add_option("--heights", a->heights, "Ellipsoidal height range LO,HI, metres (default: the metadata's)");
  cmd->add_option("--max-pairs", a->max_pairs, "Stereo pairs at most")
      ->default_val(photogrammetry::kDefaultMaxPairs);
  cmd->add_option("--bias-cauchy-px", a->bias_cauchy_px,
                  "Scale of the bias adjustment's second robust solve (Cauchy), pixels; 0: the Huber solve alone")
      ->default_val(photogrammetry::kBiasRefineCauchyScalePx)
      ->check(CLI::Range(0.0, 100.0));
  cmd->add_option("--json", a->json,
                  "Report (pairs, angles, bias adjustment, matched fractions, times; default <stem>_report.json)");
  cmd->callback([a] { RunStereoCommand(*a); });
}

}  // namespace satsplat::cli
