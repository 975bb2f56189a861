#pragma once
// What `satsplat render` writes for a view, and the training views it reads back (views.json of a tile job,
// docs/formats.md).

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

#include "splat/camera.h"
#include "splat/surfels.h"

namespace satsplat::render {

// Nodata of the ortho altitude GeoTIFF (as DFC2019 and the exported DSMs).
inline constexpr float kAltitudeNodata = -9999.0f;
// A pixel of an ortho view has an altitude where the surface is opaque, alpha > 0.5 (as the DSM export).
inline constexpr float kAltitudeMinAlpha = 0.5f;

// The 8-bit PNG stretch: byte = round(255 clamp(v, 0, 1)). The model renders in the source images' own scale
// (digital number / 255 of 8-bit sources), so this is the identity on that scale and the same as the tile job's
// renders/<image>.png. `rgb` is 3 x H x W. With `valid` (1 x H x W) an RGBA PNG, transparent where valid <= 0.5
// (the pixels `satsplat eval images` leaves out). Written atomically.
void WriteViewPng(const std::filesystem::path& path, const splat::Image<float>& rgb,
                  const splat::Image<float>* valid = nullptr);

// 1 where the surface a pixel sees lies inside the box's x, y extent (frame coordinates), else 0: the point p with
// W p + b = the pixel and p.z = its altitude. A truth render clipped by it shows what a tile's model can show (the
// scene outside the tile neither scored nor missing). `altitude` is 1 x H x W, the camera's size.
splat::Image<float> InsideBoxMask(const splat::AffineCamera& camera, const splat::Image<float>& altitude,
                                  const Eigen::Vector3d& box_min, const Eigen::Vector3d& box_max);

// The altitude of an ortho (elevation 90) view as a Float32 GeoTIFF in the model's UTM zone: ellipsoidal height
// origin_h + A where alpha > kAltitudeMinAlpha, else kAltitudeNodata. The geotransform is the inverse of the
// camera's W restricted to (x, y) (a nadir camera has no z column), so a rotated view (azimuth != 0) has a rotated
// geotransform. Throws satsplat::Error when the camera is not a nadir one (W's z column not zero).
void WriteOrthoAltitude(const std::filesystem::path& path, const splat::AffineCamera& camera,
                        const splat::Image<float>& altitude, const splat::Image<float>& alpha, int utm_epsg,
                        const Eigen::Vector3d& origin_utm_h);

// One training view of a tile job's views.json: its camera (W, b, width, height over the tile frame) and sun.
struct StoredView {
  std::string name;
  splat::AffineCamera camera;
  Eigen::Vector3d sun_dir_in_tile = Eigen::Vector3d::UnitZ();
};
struct StoredViews {
  int utm_epsg = 0;
  Eigen::Vector3d origin_utm_h = Eigen::Vector3d::Zero();
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero(), box_max = Eigen::Vector3d::Zero();  // tile frame
  double source_gsd_m = 0;
  std::vector<StoredView> views;
};
// Reads views.json (format "satsplat-views", version 1). FileError naming the file when it is missing, of another
// format or version, or a field is missing or mistyped.
StoredViews ReadStoredViews(const std::filesystem::path& path);

}  // namespace satsplat::render
