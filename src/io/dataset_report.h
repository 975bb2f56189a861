#pragma once
// The figures of `satsplat dataset info`: per image its size, time, sun (metadata and computed), view incidence,
// footprint and affine-fit residual; per pair the intersection angle of the views.

#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <vector>

#include "io/dataset.h"

namespace satsplat::io {

// The paper's practical minimum number of images for a stable reconstruction ("Practical considerations").
inline constexpr int kMinImagesForStableReconstruction = 12;

// Per image, the altitude range is the metadata's, else the truth DSM's, else the RPC's height offset +-
// kDefaultHeightHalfRangeM (io/dataset.h).

struct ImageReport {
  std::string name;
  int width = 0, height = 0;
  std::optional<std::string> acquisition_time;  // ISO 8601 UTC
  std::optional<double> sun_azimuth_deg, sun_elevation_deg;
  std::optional<double> sun_computed_azimuth_deg, sun_computed_elevation_deg;
  double incidence_zenith_deg = 0, incidence_azimuth_deg = 0;
  double footprint_height_m = 0;
  double min_alt_m = 0, max_alt_m = 0;
  std::string altitude_source;                    // "metadata", "truth DSM" or "RPC default"
  std::vector<Eigen::Vector2d> footprint_lonlat;  // corners localized at footprint_height_m
  double affine_rms_px = 0, affine_max_px = 0;
};

struct PairReport {
  std::string a, b;
  double intersection_angle_deg = 0;
};

struct DatasetReport {
  std::string root, layout, aoi;
  std::string utm_zone;
  Eigen::Vector2d centre_lonlat = Eigen::Vector2d::Zero();
  std::vector<ImageReport> images;
  std::vector<PairReport> pairs;
  std::vector<std::string> warnings;
};

DatasetReport BuildDatasetReport(const Dataset& ds);
nlohmann::json ToJson(const DatasetReport& r);
std::string ToText(const DatasetReport& r);

}  // namespace satsplat::io
