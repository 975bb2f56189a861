#pragma once
// A small tile job folder as the tile job leaves it (metrics.json, dsm.tif, initialise/dsm.tif, renders/,
// views/, stages.json, job.toml), with or without a ground-truth DSM, for the report's tests.

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "io/quicklook.h"
#include "io/raster.h"
#include "test_util.h"
#include "util/atomic_file.h"

namespace satsplat::report {

inline constexpr int kFixturePx = 40;
inline constexpr double kFixtureGsd = 0.5;
inline constexpr double kFixtureE0 = 500000, kFixtureN0 = 3000000;

// A DSM of a box-shaped building on a slope, shifted up by dz.
inline void WriteFixtureDsm(const std::filesystem::path& path, double dz) {
  std::filesystem::create_directories(path.parent_path());
  io::Image img(kFixturePx, kFixturePx, 1);
  for (int r = 0; r < kFixturePx; ++r)
    for (int c = 0; c < kFixturePx; ++c) {
      const bool building = r > 10 && r < 25 && c > 12 && c < 30;
      img.at(0, r, c) = float(20 + 0.05 * c + (building ? 8 : 0) + dz);
    }
  io::GeoTiffOptions o;
  o.nodata = -9999.0;
  io::GeoReference g;
  g.geotransform = {kFixtureE0, kFixtureGsd, 0, kFixtureN0, 0, -kFixtureGsd};
  g.epsg = 32617;
  o.georeference = g;
  io::WriteGeoTiff(path, img, o);
}

inline void WriteFixturePng(const std::filesystem::path& path, int seed) {
  std::filesystem::create_directories(path.parent_path());
  io::RgbImage img(24, 16);
  for (int r = 0; r < img.height; ++r)
    for (int c = 0; c < img.width; ++c)
      for (int b = 0; b < 3; ++b) img.at(r, c)[b] = std::uint8_t((r * 7 + c * 11 + b * 50 + seed * 13) % 256);
  io::WritePng(path, img);
}

// The folder; `truth` adds truth/gt_DSM.tif (the final DSM 0.3 m low) and names it in metrics.json.
inline std::filesystem::path WriteTileFixture(const std::string& name, bool truth) {
  namespace fs = std::filesystem;
  const fs::path out = testing::FreshDir("report", name);
  WriteFixtureDsm(out / "dsm.tif", 0.0);
  WriteFixtureDsm(out / "initialise" / "dsm.tif", 1.5);
  for (int i = 0; i < 3; ++i) {
    const std::string png = "IMG_" + std::to_string(i) + ".png";
    WriteFixturePng(out / "renders" / png, i);
    WriteFixturePng(out / "views" / png, i + 1);
  }
  nlohmann::json m = {{"format", "satsplat-metrics"},
                      {"version", 1},
                      {"surfels", 1234},
                      {"images", 3},
                      {"psnr_before_db", 18.5},
                      {"psnr_after_db", 24.25},
                      {"dsm_measured_fraction", 0.97},
                      {"dsm_filled_cells", 12},
                      {"dsm_fill", "onion-peel"}};
  if (truth) {
    WriteFixtureDsm(out / "truth" / "gt_DSM.tif", 0.3);
    m["truth"] = {{"dsm", (out / "truth" / "gt_DSM.tif").string()}, {"dsm_txt", ""}, {"cls", ""}};
    m["mae_reg_m"] = 0.0;
    m["dsm_eval"] = {{"exported", {{"mae_reg_m", 0.0}, {"mae_m", 0.3}}}};
  }
  WriteTextAtomically(out / "metrics.json", m.dump(2));
  WriteTextAtomically(out / "job.toml", "[optimise]\niterations = 200 # <b>not markup</b>\n");
  const nlohmann::json stages = {
      {"format", "satsplat-stages"},
      {"version", 1},
      {"stages",
       {{{"name", "initialise"}, {"seconds", 0.5}, {"completed_utc", "2026-12-22T00:00:00Z"}, {"model", ""}},
        {{"name", "optimise"}, {"seconds", 61.25}, {"completed_utc", "2026-12-22T00:01:00Z"}, {"model", ""}}}}};
  WriteTextAtomically(out / "stages.json", stages.dump(2));
  return out;
}

}  // namespace satsplat::report
