#include "synth/synth.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "geo/frame.h"
#include "geo/sun.h"
#include "io/dataset.h"
#include "io/raster.h"
#include "io/satnerf_json.h"
#include "synth/camera.h"
#include "synth/init_dsm.h"
#include "synth/render.h"
#include "synth/scene.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/rng.h"
#include "util/timer.h"

namespace satsplat::synth {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// Acquisition windows: WorldView passes over Jacksonville near 16:00 UTC (11:00 local).
constexpr int kFirstYear = 2014, kLastYear = 2020;
constexpr double kPassStartUtcH = 15.6, kPassEndUtcH = 16.4;
// Every fourth image falls in the same season, so any preset spans all four.
constexpr int kSeasonStartMonth[4] = {12, 3, 6, 9};
// Border around the AOI's projection in each image, in pixels.
constexpr int kImageBorderPx = 8;
// A test image every kTestEvery images (Sat-NeRF style train/test split).
constexpr int kTestEvery = 6;

UtcTime RandomTime(Rng& rng, int index) {
  UtcTime t;
  t.year = int(rng.Integer(kFirstYear, kLastYear));
  t.month = (kSeasonStartMonth[index % 4] - 1 + int(rng.Integer(0, 2))) % 12 + 1;
  t.day = int(rng.Integer(1, 28));
  const double hours = rng.Uniform(kPassStartUtcH, kPassEndUtcH);
  t.hour = int(hours);
  t.minute = int((hours - t.hour) * 60);
  t.second = double(int(rng.Integer(0, 59)));
  return t;
}

// 0 at the height of summer (day 200), 1 in deep winter.
double Winter(const UtcTime& t) {
  const double doy = (t.month - 1) * 30.4 + t.day;
  return 0.5 * (1 - std::cos(2 * M_PI * (doy - 200) / 365.25));
}

io::GeoReference UtmGrid(const geo::UtmZone& zone, double e_ll, double n_ll, int size, double gsd) {
  return io::GeoReference{{e_ll, gsd, 0, n_ll + size * gsd, 0, -gsd}, zone.Epsg(), ""};
}

}  // namespace

SynthSummary Synthesize(const SynthOptions& opt) {
  Timer timer;
  const ScenePreset preset = PresetByName(opt.preset);
  SATSPLAT_CHECK(!opt.out.empty(), "synth needs an output folder");
  std::error_code ec;
  if (fs::exists(opt.out, ec) && !(fs::is_directory(opt.out, ec) && fs::is_empty(opt.out, ec))) {
    FailFile(opt.out.string(), "exists and is not an empty folder; choose a new output folder");
  }
  const fs::path parent = fs::absolute(opt.out).parent_path();
  fs::create_directories(parent, ec);
  if (ec) FailFile(parent.string(), "cannot create folder: {}", ec.message());
  const fs::path tmp = TemporaryPathFor(fs::absolute(opt.out));
  fs::create_directories(tmp / "init");
  fs::create_directories(tmp / "satnerf");
  if (opt.mono_depth) fs::create_directories(tmp / "depth");

  SynthSummary summary;
  summary.aoi = fmt::format("SYN_{:03d}", opt.seed % 1000);
  summary.out = opt.out;
  try {
    spdlog::info("synth: preset {} seed {}: generating the scene", preset.name, opt.seed);
    const Scene scene = GenerateScene(preset, opt.seed);
    // Tile frame at the site, origin on a whole metre of UTM.
    const geo::TileFrame site = geo::TileFrame::AtLonLat(opt.site_lon_deg, opt.site_lat_deg, 0.0);
    const geo::TileFrame frame(site.zone(),
                               Eigen::Vector3d(std::round(site.origin().x()), std::round(site.origin().y()), 0.0));
    const double half = scene.half_aoi();
    const double min_alt = std::floor(scene.height.min_height() - 2.0);
    const double max_alt = std::ceil(scene.height.max_height() + 2.0);

    // Truth DSM and classes: pixel centres are cell centres of the scene (kCellsPerTruthPixel).
    const int size = int(std::lround(preset.aoi_m / kTruthGsdM));
    io::Image dsm(size, size, 1), cls(size, size, 1);
    for (int r = 0; r < size; ++r)
      for (int c = 0; c < size; ++c) {
        const double x = -half + (c + 0.5) * kTruthGsdM, y = half - (r + 0.5) * kTruthGsdM;
        dsm.at(0, r, c) = scene.height.HeightAt(x, y);
        const std::int64_t cell = scene.height.CellIndex(x, y);
        cls.at(0, r, c) = scene.las_class[std::size_t(cell)];
      }
    const double e_ll = frame.origin().x() - half, n_ll = frame.origin().y() - half;
    const io::GeoReference grid = UtmGrid(frame.zone(), e_ll, n_ll, size, kTruthGsdM);
    io::GeoTiffOptions dsm_opt;
    dsm_opt.nodata = kDsmNodata;
    dsm_opt.georeference = grid;
    io::WriteGeoTiff(tmp / (summary.aoi + "_DSM.tif"), dsm, dsm_opt);
    WriteTextAtomically(tmp / (summary.aoi + "_DSM.txt"),
                        fmt::format("{:.3f}\n{:.3f}\n{}\n{:.3f}\n", e_ll, n_ll, size, kTruthGsdM));
    io::GeoTiffOptions cls_opt;
    cls_opt.type = io::SampleType::kByte;
    cls_opt.georeference = grid;
    io::WriteGeoTiff(tmp / (summary.aoi + "_CLS.tif"), cls, cls_opt);
    io::WriteGeoTiff(tmp / "init" / (summary.aoi + "_DSM_init.tif"),
                     DegradeDsm(dsm, cls, kTruthGsdM, opt.seed ^ 0x1417ull), dsm_opt);

    Rng rng(opt.seed * 7919 + 17);
    json truth_images = json::array();
    std::string train, test;
    const Eigen::Vector3d lo(-half, -half, min_alt), hi(half, half, max_alt);
    for (int i = 0; i < preset.num_images; ++i) {
      SynthImageInfo info;
      info.name = fmt::format("{}_{:03d}_RGB", summary.aoi, i + 1);
      const UtcTime when = RandomTime(rng, i);
      info.acquisition_time = when.Iso8601();
      info.off_nadir_deg = rng.Uniform(preset.off_nadir_min_deg, preset.off_nadir_max_deg);
      info.view_azimuth_deg = rng.Uniform(0, 360);
      info.gsd_m = rng.Uniform(preset.gsd_min_m, preset.gsd_max_m);
      const double yaw = rng.Uniform(-8, 8);
      const SatelliteCamera cam =
          MakeSatelliteCamera(Eigen::Vector3d(0, 0, 0.5 * (min_alt + max_alt)), info.off_nadir_deg,
                              info.view_azimuth_deg, yaw, info.gsd_m, lo, hi, kImageBorderPx);
      info.width = cam.width;
      info.height = cam.height;
      const geo::SolarPosition sun = geo::ComputeSolarPosition(when, opt.site_lon_deg, opt.site_lat_deg);
      info.sun_azimuth_deg = sun.azimuth_deg;
      info.sun_elevation_deg = sun.elevation_deg;
      ViewConditions cond;
      const double convergence = frame.MeridianConvergenceDeg(opt.site_lon_deg, opt.site_lat_deg);
      cond.sun_dir_in_tile = geo::SunDirection(sun.azimuth_deg - convergence, sun.elevation_deg);
      cond.ambient = rng.Uniform(0.25, 0.45);
      const double g = rng.Uniform(0.85, 1.15);
      cond.gain =
          Eigen::Vector3d(g * rng.Uniform(0.95, 1.05), g * rng.Uniform(0.95, 1.05), g * rng.Uniform(0.95, 1.05));
      cond.bias = Eigen::Vector3d::Constant(rng.Uniform(-0.02, 0.03));
      cond.winter = Winter(when);
      cond.noise_seed = opt.seed * 1000003ull + std::uint64_t(i);
      cond.samples_per_axis = preset.samples_per_axis;
      const DatedSurface surface = StampCars(scene, opt.seed * 31 + std::uint64_t(i), preset.cars_per_hectare);
      spdlog::info("synth: {} {}x{} px, off-nadir {:.1f} deg, sun el {:.1f} deg", info.name, cam.width, cam.height,
                   info.off_nadir_deg, sun.elevation_deg);
      const RenderedView view = RenderView(scene, surface, cam, cond);

      RpcFit fit = FitRpc(cam, frame, min_alt - 10, max_alt + 10);
      info.rpc_rms_px = fit.rms_px;
      info.rpc_max_px = fit.max_px;
      if (opt.rpc_bias_px > 0) {
        const double a = rng.Uniform(0, 2 * M_PI);
        info.bias_col_px = opt.rpc_bias_px * std::cos(a);
        info.bias_row_px = opt.rpc_bias_px * std::sin(a);
        fit.rpc.col_offset += info.bias_col_px;
        fit.rpc.row_offset += info.bias_row_px;
      }
      io::GeoTiffOptions img_opt;
      img_opt.type = io::SampleType::kByte;
      img_opt.rpc = fit.rpc;
      img_opt.metadata = {{"ACQUISITION_TIME", info.acquisition_time},
                          {"SUN_AZIMUTH", fmt::format("{:.6f}", info.sun_azimuth_deg)},
                          {"SUN_ELEVATION", fmt::format("{:.6f}", info.sun_elevation_deg)},
                          {"MIN_ALT", fmt::format("{:.1f}", min_alt)},
                          {"MAX_ALT", fmt::format("{:.1f}", max_alt)}};
      io::WriteGeoTiff(tmp / (info.name + ".tif"), view.rgb, img_opt);
      if (opt.mono_depth) {
        io::GeoTiffOptions depth_opt;
        depth_opt.type = io::SampleType::kFloat32;
        io::WriteGeoTiff(tmp / "depth" / (info.name + ".tif"),
                         SimulateMonoDepth(view.range_m, cam.width, cam.height, cond.noise_seed ^ 0x5eedd3e7ull),
                         depth_opt);
      }

      io::SatImage meta;
      meta.name = info.name;
      meta.image_path = fs::path("..") / (info.name + ".tif");
      meta.width = cam.width;
      meta.height = cam.height;
      meta.rpc = fit.rpc;
      meta.acquisition_time = when;
      meta.sun_azimuth_deg = info.sun_azimuth_deg;
      meta.sun_elevation_deg = info.sun_elevation_deg;
      meta.min_alt_m = min_alt;
      meta.max_alt_m = max_alt;
      for (const auto& px :
           {Eigen::Vector2d(-0.5, -0.5), Eigen::Vector2d(cam.width - 0.5, -0.5),
            Eigen::Vector2d(cam.width - 0.5, cam.height - 0.5), Eigen::Vector2d(-0.5, cam.height - 0.5)}) {
        meta.footprint_lonlat.push_back(fit.rpc.Localize(px, 0.5 * (min_alt + max_alt)));
      }
      io::SatImage json_meta = meta;
      json_meta.image_path = "../" + info.name + ".tif";
      io::WriteSatNerfJson(tmp / "satnerf" / (info.name + ".json"), json_meta);
      ((i % kTestEvery == kTestEvery - 1) ? test : train) += info.name + ".json\n";
      truth_images.push_back({{"name", info.name},
                              {"width", cam.width},
                              {"height", cam.height},
                              {"acquisition_time", info.acquisition_time},
                              {"gsd_m", info.gsd_m},
                              {"off_nadir_deg", info.off_nadir_deg},
                              {"view_azimuth_deg", info.view_azimuth_deg},
                              {"yaw_deg", yaw},
                              {"sun_azimuth_deg", info.sun_azimuth_deg},
                              {"sun_elevation_deg", info.sun_elevation_deg},
                              {"ambient", cond.ambient},
                              {"gain", {cond.gain.x(), cond.gain.y(), cond.gain.z()}},
                              {"bias", {cond.bias.x(), cond.bias.y(), cond.bias.z()}},
                              {"winter", cond.winter},
                              {"rpc_fit_rms_px", info.rpc_rms_px},
                              {"rpc_fit_max_px", info.rpc_max_px},
                              {"rpc_bias_px", {info.bias_col_px, info.bias_row_px}},
                              {"camera_centre_tile_m", {cam.centre.x(), cam.centre.y(), cam.centre.z()}}});
      summary.images.push_back(info);
    }
    WriteTextAtomically(tmp / "satnerf" / "train.txt", train);
    WriteTextAtomically(tmp / "satnerf" / "test.txt", test);
    const json truth = {{"format", "satsplat-synth"},
                        {"version", 1},
                        {"preset", preset.name},
                        {"seed", opt.seed},
                        {"aoi", summary.aoi},
                        {"site_lonlat", {opt.site_lon_deg, opt.site_lat_deg}},
                        {"utm_epsg", frame.zone().Epsg()},
                        {"tile_origin_utm", {frame.origin().x(), frame.origin().y(), frame.origin().z()}},
                        {"aoi_m", preset.aoi_m},
                        {"altitude_range_m", {min_alt, max_alt}},
                        {"images", truth_images}};
    WriteTextAtomically(tmp / "synth_truth.json", truth.dump(2) + "\n");
    if (fs::exists(opt.out)) fs::remove(opt.out);  // the empty folder the caller made
    fs::rename(tmp, opt.out);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  summary.seconds = timer.Seconds();
  return summary;
}

}  // namespace satsplat::synth
