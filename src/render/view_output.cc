#include "render/view_output.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>

#include "io/quicklook.h"
#include "io/raster.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::render {
namespace fs = std::filesystem;
using nlohmann::json;

void WriteViewPng(const fs::path& path, const splat::Image<float>& rgb, const splat::Image<float>* valid) {
  SATSPLAT_CHECK(rgb.channels == 3, "a view PNG needs 3 channels, got {}", rgb.channels);
  SATSPLAT_CHECK(!valid || (valid->channels == 1 && valid->width == rgb.width && valid->height == rgb.height),
                 "a view PNG's validity mask must be 1 x {} x {}", rgb.height, rgb.width);
  io::RgbImage png(rgb.width, rgb.height);
  for (int r = 0; r < rgb.height; ++r)
    for (int c = 0; c < rgb.width; ++c)
      for (int ch = 0; ch < 3; ++ch) {
        png.at(r, c)[ch] = std::uint8_t(std::lround(255.0 * std::clamp(double(rgb.at(ch, r, c)), 0.0, 1.0)));
      }
  if (!valid) {
    io::WritePng(path, png);
    return;
  }
  std::vector<std::uint8_t> alpha(valid->data.size());
  for (std::size_t k = 0; k < alpha.size(); ++k) alpha[k] = valid->data[k] > 0.5f ? 255 : 0;
  io::WritePng(path, png, &alpha);
}

splat::Image<float> InsideBoxMask(const splat::AffineCamera& camera, const splat::Image<float>& altitude,
                                  const Eigen::Vector3d& box_min, const Eigen::Vector3d& box_max) {
  SATSPLAT_CHECK(altitude.channels == 1 && altitude.width == camera.width && altitude.height == camera.height,
                 "InsideBoxMask: the altitude map must be 1 x {} x {}", camera.height, camera.width);
  Eigen::Matrix3d m;
  m.topRows<2>() = camera.W;
  m.row(2) = Eigen::RowVector3d(0, 0, 1);
  SATSPLAT_CHECK(std::abs(m.determinant()) > 1e-12 * camera.W.squaredNorm(),
                 "InsideBoxMask: a horizontal camera does not resolve ground points");
  const Eigen::Matrix3d inv = m.inverse();
  splat::Image<float> mask(1, camera.height, camera.width);
  for (int r = 0; r < camera.height; ++r)
    for (int c = 0; c < camera.width; ++c) {
      const Eigen::Vector3d p = inv * Eigen::Vector3d(c - camera.b.x(), r - camera.b.y(), altitude.at(0, r, c));
      const bool inside =
          p.x() >= box_min.x() && p.x() <= box_max.x() && p.y() >= box_min.y() && p.y() <= box_max.y();
      mask.at(0, r, c) = inside ? 1.0f : 0.0f;
    }
  return mask;
}

void WriteOrthoAltitude(const fs::path& path, const splat::AffineCamera& cam, const splat::Image<float>& altitude,
                        const splat::Image<float>& alpha, int utm_epsg, const Eigen::Vector3d& origin) {
  SATSPLAT_CHECK(cam.W.col(2).cwiseAbs().maxCoeff() <= 1e-9 * cam.W.cwiseAbs().maxCoeff(),
                 "an altitude GeoTIFF needs an ortho (elevation 90) view");
  const Eigen::Matrix2d K = cam.W.leftCols<2>().inverse();
  const Eigen::Vector2d corner = K * (Eigen::Vector2d(-0.5, -0.5) - cam.b);
  io::GeoTiffOptions go;
  go.nodata = kAltitudeNodata;
  go.georeference = io::GeoReference{
      {origin.x() + corner.x(), K(0, 0), K(0, 1), origin.y() + corner.y(), K(1, 0), K(1, 1)}, utm_epsg, ""};
  io::Image out(altitude.width, altitude.height, 1, kAltitudeNodata);
  for (int r = 0; r < altitude.height; ++r)
    for (int c = 0; c < altitude.width; ++c) {
      if (alpha.at(0, r, c) > kAltitudeMinAlpha) out.at(0, r, c) = altitude.at(0, r, c) + float(origin.z());
    }
  io::WriteGeoTiff(path, out, go);
}

StoredViews ReadStoredViews(const fs::path& path) {
  if (!fs::is_regular_file(path)) FailFile(path.string(), "no training views file (a tile job's views.json)");
  StoredViews out;
  try {
    const json j = json::parse(ReadTextFile(path));
    if (j.at("format").get<std::string>() != "satsplat-views" || j.at("version").get<int>() != 1) {
      FailFile(path.string(), "not a satsplat-views file of version 1");
    }
    out.utm_epsg = j.at("utm_epsg").get<int>();
    for (int k = 0; k < 3; ++k) out.origin_utm_h[k] = j.at("origin_utm_h").at(k).get<double>();
    const json& box = j.at("box_in_tile");
    out.box_min = Eigen::Vector3d(box.at(0), box.at(1), box.at(2));
    out.box_max = Eigen::Vector3d(box.at(3), box.at(4), box.at(5));
    out.source_gsd_m = j.at("source_gsd_m").get<double>();
    for (const json& v : j.at("views")) {
      StoredView s;
      s.name = v.at("name").get<std::string>();
      s.camera.width = v.at("width").get<int>();
      s.camera.height = v.at("height").get<int>();
      for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 3; ++c) s.camera.W(r, c) = v.at("W").at(r).at(c).get<double>();
      for (int r = 0; r < 2; ++r) s.camera.b[r] = v.at("b").at(r).get<double>();
      for (int k = 0; k < 3; ++k) s.sun_dir_in_tile[k] = v.at("sun_dir_in_tile").at(k).get<double>();
      out.views.push_back(s);
    }
  } catch (const json::exception& e) {
    FailFile(path.string(), "malformed views file: {}", e.what());
  }
  return out;
}

}  // namespace satsplat::render
