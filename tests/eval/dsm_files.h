#pragma once
// GeoTIFF fixtures for the file-level and command-line DSM evaluation tests: the synthetic scene of
// dsm_scene.h written on UTM 17N (Jacksonville) grids.

#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <string>

#include "dsm_scene.h"
#include "io/raster.h"

namespace satsplat::eval::testing {

inline constexpr int kUtm17N = 32617;
// Upper-left corner of the evaluation box; its DSM.txt gives the lower-left corner.
inline constexpr double kBoxEasting = 435000.0;
inline constexpr double kBoxNorthingTop = 3358064.0;
inline constexpr int kBoxPx = 128;
inline constexpr double kBoxGsd = 0.5;

inline std::filesystem::path FreshDir(const std::string& name) {
  const std::filesystem::path d = std::filesystem::temp_directory_path() / ("satsplat_eval_" + name);
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// A raster whose pixel (r, c) holds value(x, y) at its centre, x, y in metres from the box's upper-left corner.
inline void WriteGrid(const std::filesystem::path& path, int width, int height, double ulx, double uly, double px,
                      const std::function<double(double, double)>& value, std::optional<int> epsg = kUtm17N,
                      std::optional<double> nodata = std::nullopt) {
  io::Image img(width, height, 1);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c) {
      const double e = ulx + (c + 0.5) * px, n = uly - (r + 0.5) * px;
      img.at(0, r, c) = static_cast<float>(value(e - kBoxEasting, n - kBoxNorthingTop));
    }
  io::GeoTiffOptions o;
  o.nodata = nodata;
  if (epsg) o.georeference = io::GeoReference{{ulx, px, 0, uly, 0, -px}, *epsg, ""};
  io::WriteGeoTiff(path, img, o);
}

// gt(x, y) = f(x + 1.5, y - 1.0) + 2: the offset (1.5 m, -1.0 m, +2.0 m).
inline double ShiftedScene(double x, double y) { return SceneHeight(x + 1.5, y - 1.0) + 2.0; }

inline void WriteDsmTxt(const std::filesystem::path& path, double easting_ll, double northing_ll, int size,
                        double gsd) {
  std::ofstream(path) << std::fixed << easting_ll << "\n" << northing_ll << "\n" << size << "\n" << gsd << "\n";
}

// The standard fixture: GT on the box, its DSM.txt, a prediction 10 m larger on every side, and classes
// (buildings 6, ground 2, a water strip 9 on the 16 eastern-most columns where the prediction is 8 m off).
struct DsmFixture {
  std::filesystem::path dir, gt, gt_txt, pred, cls;
};

inline DsmFixture WriteFixture(const std::string& name) {
  DsmFixture f;
  f.dir = FreshDir(name);
  f.gt = f.dir / "AOI_DSM.tif";
  f.gt_txt = f.dir / "AOI_DSM.txt";
  f.pred = f.dir / "pred_dsm.tif";
  f.cls = f.dir / "AOI_CLS.tif";
  const double size_m = kBoxPx * kBoxGsd;
  WriteGrid(f.gt, kBoxPx, kBoxPx, kBoxEasting, kBoxNorthingTop, kBoxGsd, ShiftedScene);
  WriteDsmTxt(f.gt_txt, kBoxEasting, kBoxNorthingTop - size_m, kBoxPx, kBoxGsd);
  const auto water = [&](double x) { return x + 1.5 > size_m - 8.0; };  // in the prediction's frame
  WriteGrid(f.pred, kBoxPx + 40, kBoxPx + 40, kBoxEasting - 10, kBoxNorthingTop + 10, kBoxGsd,
            [&](double x, double y) { return SceneHeight(x, y) + (x > size_m - 8.0 ? 8.0 : 0.0); });
  WriteGrid(f.cls, kBoxPx, kBoxPx, kBoxEasting, kBoxNorthingTop, kBoxGsd, [&](double x, double y) {
    if (water(x)) return 9.0;
    return SceneBuilding(x + 1.5, y - 1.0) ? 6.0 : 2.0;
  });
  return f;
}

}  // namespace satsplat::eval::testing
