#include "synth/truth_view.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "synth/render.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::synth {
namespace fs = std::filesystem;
using nlohmann::json;

TruthView RenderTruthView(const Scene& scene, const splat::AffineCamera& cam, const TruthViewOptions& o) {
  cam.Check();
  SATSPLAT_CHECK(o.samples_per_axis >= 1, "truth view: samples per axis must be >= 1, got {}", o.samples_per_axis);
  const Eigen::Vector3d d = cam.ViewDirection();
  SATSPLAT_CHECK(d.z() < 0, "truth view: the camera must look down");
  // [W; e_z] p = (pixel - b, top) gives the ray's start at the altitude `top`.
  Eigen::Matrix3d M;
  M << cam.W, Eigen::RowVector3d(0, 0, 1);
  const Eigen::Matrix3d K = M.inverse();
  const double top = double(scene.height.max_height()) + 1.0;
  const DatedSurface surface{scene.height, scene.albedo};
  const int n = o.samples_per_axis;
  TruthView out{splat::Image<float>(3, cam.height, cam.width), splat::Image<float>(1, cam.height, cam.width)};
#pragma omp parallel for schedule(dynamic, 4)
  for (int row = 0; row < cam.height; ++row) {
    for (int col = 0; col < cam.width; ++col) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double z_sum = 0;
      for (int sy = 0; sy < n; ++sy)
        for (int sx = 0; sx < n; ++sx) {
          const Eigen::Vector2d px(col - 0.5 + (sx + 0.5) / n, row - 0.5 + (sy + 0.5) / n);
          const Eigen::Vector3d start = K * Eigen::Vector3d(px.x() - cam.b.x(), px.y() - cam.b.y(), top);
          const auto hit = surface.height.Intersect(start, d);
          if (!hit) {
            z_sum += surface.height.min_height();
            continue;
          }
          z_sum += hit->point.z();
          const double lit =
              o.sun_dir_in_tile && surface.height.Occluded(hit->point, *o.sun_dir_in_tile) ? 0.0 : 1.0;
          const Eigen::Vector3d a = SurfaceAlbedo(scene, surface, *hit, o.winter).cast<double>();
          sum += (o.gain.cwiseProduct(a) + o.bias) * (lit + o.ambient * (1 - lit));
        }
      const double inv = 1.0 / (n * n);
      for (int b = 0; b < 3; ++b) out.rgb.at(b, row, col) = float(sum[b] * inv);
      out.altitude.at(0, row, col) = float(z_sum * inv);
    }
  }
  return out;
}

TruthScene LoadTruthScene(const fs::path& dir) {
  const fs::path path = dir / "synth_truth.json";
  if (!fs::is_regular_file(path))
    FailFile(path.string(), "no synthetic scene truth here (satsplat synth writes it)");
  try {
    const json j = json::parse(ReadTextFile(path));
    if (j.at("format").get<std::string>() != "satsplat-synth" || j.at("version").get<int>() != 1) {
      FailFile(path.string(), "not a satsplat-synth file of version 1");
    }
    const ScenePreset preset = PresetByName(j.at("preset").get<std::string>());
    TruthScene t{GenerateScene(preset, j.at("seed").get<std::uint64_t>())};
    t.utm_epsg = j.at("utm_epsg").get<int>();
    for (int k = 0; k < 3; ++k) t.origin_utm_h[k] = j.at("tile_origin_utm").at(k).get<double>();
    t.site_lon_deg = j.at("site_lonlat").at(0).get<double>();
    t.site_lat_deg = j.at("site_lonlat").at(1).get<double>();
    double gsd = 0;
    for (const json& im : j.at("images")) gsd += im.at("gsd_m").get<double>();
    t.mean_gsd_m = j.at("images").empty() ? 0.0 : gsd / double(j.at("images").size());
    return t;
  } catch (const json::exception& e) {
    FailFile(path.string(), "malformed: {}", e.what());
  }
}

}  // namespace satsplat::synth
