#pragma once
// One in-memory description of a multi-date satellite dataset, read from three layouts:
//  (a) DFC2019 Track 3: <AOI>_<NNN>_RGB.tif with RPCs in the GDAL metadata, truth <AOI>_DSM.tif + <AOI>_DSM.txt
//      (easting northing size gsd of the lower-left corner) and <AOI>_CLS.tif (LAS classes) beside them;
//  (b) Sat-NeRF / EOGS: one JSON per image (rpcm RPC dict, sun angles as strings, acquisition_date
//      YYYYMMDDhhmmss, geojson footprint, min_alt / max_alt), train.txt / test.txt when present; the image named
//      by `img` is used when it lies beside the JSON, otherwise the dataset is metadata-only;
//  (c) any folder of GeoTIFFs whose RPCs GDAL reads (TIFF tag, .RPB or _rpc.txt sidecars).

#include <Eigen/Core>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "geo/rpc.h"
#include "util/time.h"

namespace satsplat::io {

enum class DatasetLayout { kDfc2019, kSatNerf, kGeoTiffRpc };
const char* LayoutName(DatasetLayout layout);

// LAS classification codes of the DFC2019 CLS rasters.
enum LasClass : int {
  kLasGround = 2,
  kLasTree = 5,
  kLasBuilding = 6,
  kLasWater = 9,
  kLasBridge = 17,
  kLasUnlabeled = 65,
};

struct SatImage {
  std::string name;                     // file stem, e.g. "JAX_068_001_RGB"
  std::filesystem::path image_path;     // empty for metadata-only datasets
  std::filesystem::path metadata_path;  // the JSON, or the image itself
  int width = 0, height = 0;
  int bands = 0;            // 0 when no image file
  int bits_per_sample = 0;  // 8, 16, ... (0 when no image file)
  geo::RpcModel rpc;
  std::optional<UtcTime> acquisition_time;
  std::optional<double> sun_azimuth_deg;    // metadata, clockwise from north
  std::optional<double> sun_elevation_deg;  // metadata
  std::optional<double> min_alt_m, max_alt_m;
  std::vector<Eigen::Vector2d> footprint_lonlat;  // from metadata (geojson) when given
  // A monocular depth map of the image when the dataset has one: <root>/depth/<name>.tif (or depth/ beside the
  // image), one band, the image's size, relative depth (larger = further; invert a network's disparity first).
  std::filesystem::path depth_path;
};

// <AOI>_DSM.txt of DFC2019: the lower-left corner (easting, northing), the size in pixels and the GSD.
struct DsmGridInfo {
  double easting = 0, northing = 0;
  int size = 0;
  double gsd = 0;
};
DsmGridInfo ReadDsmTxt(const std::filesystem::path& path);

struct Dataset {
  std::filesystem::path root;
  DatasetLayout layout = DatasetLayout::kGeoTiffRpc;
  std::string aoi;  // e.g. "JAX_068" (DFC2019 and Sat-NeRF names), else the folder name
  std::vector<SatImage> images;
  std::optional<std::filesystem::path> truth_dsm, truth_dsm_txt, truth_cls;
  std::vector<std::string> train, test;  // image names listed by train.txt / test.txt

  const SatImage& Find(const std::string& name) const;
};

// Reads a dataset folder, detecting its layout. Throws FileError naming the file and the problem (empty or
// unreadable folder, missing RPC, bad JSON field, truncated image, a depth map of another size, ...).
Dataset ReadDataset(const std::filesystem::path& dir);

}  // namespace satsplat::io
