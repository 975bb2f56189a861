// satsplat render MODEL --out DIR [--view AZ,EL,ZOOM] [--target E,N[,H]] [--orbit N --elevation EL]
//                 [--zoom-steps K] [--sun AZ,EL | --sun-time UTC] [--image NAME] [--size W,H] [--gsd M]
//                 [--radiometry mean|identity] [--tile-px N]
// satsplat render MODEL --out DIR --cameras OTHER/render.json     (the views of an earlier render)
// satsplat render --truth SCENE_DIR --out DIR ...   (the true synthetic scene at the same cameras)
//
// Every input is checked before anything is written; the views are rendered into a folder beside DIR that is
// renamed to DIR at the end, so a failed run leaves nothing (docs/user-guide in README, "satsplat render").

#include "commands/render.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "commands/commands.h"
#include "commands/parse.h"
#include "compute/backend_choice.h"
#include "geo/frame.h"
#include "geo/sun.h"
#include "io/model_store.h"
#include "jobs/config.h"
#include "optim/trainer.h"
#include "render/novel_views.h"
#include "render/view_output.h"
#include "render/view_render.h"
#include "synth/truth_view.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/time.h"

namespace satsplat::cli {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// One planned output: a camera over the frame of what is rendered, and how it was asked for.
struct PlannedView {
  std::string name;
  splat::AffineCamera camera;
  std::optional<render::ViewAngles> angles;  // none: a training image's camera
  std::optional<Eigen::Vector3d> sun_dir;
  splat::Radiometry radiometry;
};

double ParseOne(const std::string& text, const std::string& option) { return ParseNumbers(text, 1, option)[0]; }

render::ViewAngles ParseView(const std::string& text) {
  const std::vector<double> v = ParseNumbers(text, 3, "--view");
  render::ViewAngles a{v[0], v[1], v[2]};
  render::CheckViewAngles(a);
  return a;
}

}  // namespace

void RunRender(const RenderArgs& a) {
  const bool truth = !a.truth.empty();
  if (truth == !a.model.empty()) Fail("render: give either MODEL or --truth SCENE_DIR");
  if (!a.image.empty() && (!a.view.empty() || a.orbit > 0 || a.zoom_steps > 0)) {
    Fail("render: --image renders the training image's own camera; it takes no --view, --orbit or --zoom-steps");
  }
  if (truth && !a.image.empty()) Fail("render: --image needs a MODEL (its views.json and radiometry)");
  if (!a.cameras.empty() &&
      (!a.view.empty() || a.orbit > 0 || a.zoom_steps > 0 || !a.image.empty() || !a.target.empty() ||
       !a.size.empty() || !a.gsd.empty() || !a.sun.empty() || !a.sun_time.empty())) {
    Fail("render: --cameras takes the views, target, size and sun from its file; give none of them besides");
  }
  if (a.orbit < 0) Fail("render: --orbit must be >= 1, got {}", a.orbit);
  if (a.orbit > 0 && a.elevation.empty()) Fail("render: --orbit needs --elevation EL");
  if (a.orbit == 0 && !a.elevation.empty()) Fail("render: --elevation goes with --orbit N");
  if (a.zoom_steps != 0 && (a.zoom_steps < 2 || a.view.empty())) {
    Fail("render: --zoom-steps K needs K >= 2 and a --view AZ,EL,ZOOM to zoom into");
  }
  if (a.orbit > 0 && a.zoom_steps > 0) Fail("render: give --orbit or --zoom-steps, not both");
  if (!a.sun.empty() && !a.sun_time.empty()) Fail("render: give --sun or --sun-time, not both");
  if (a.tile_px < 0) Fail("render: --tile-px must be >= 0, got {}", a.tile_px);
  if (a.radiometry != "mean" && a.radiometry != "identity") {
    Fail("render: --radiometry must be mean or identity, got '{}'", a.radiometry);
  }
  if (a.out.empty()) Fail("render: --out DIR is required");
  if (fs::exists(a.out) && !(fs::is_directory(a.out) && fs::is_empty(a.out))) {
    Fail("render: --out {} exists and is not an empty folder", a.out);
  }

  // What is rendered, and its frame.
  std::optional<io::StoredModel> model;
  std::optional<synth::TruthScene> scene;
  std::optional<render::StoredViews> stored_views;
  int epsg = 0;
  Eigen::Vector3d origin;
  render::RenderSettings settings;
  settings.tile_px = a.tile_px;
  // Where the model's renders run (the truth views of --truth are synth's, on the CPU).
  compute::BackendChoice choice = compute::BackendChoice::kAuto;
  try {
    choice = compute::ParseBackendChoice(a.backend);
  } catch (const Error& e) {
    Fail("render: --backend {}", e.what());
  }
  const compute::SelectedBackend selected = compute::SelectBackend(choice, -1);
  const splat::RasterBackend* backend = selected.raster;
  if (!a.model.empty() && backend->on_device()) spdlog::info("render: {}", selected.description);
  bool model_shadows = true;
  Eigen::Vector3d lo, hi;  // extent (frame), for the default target and size
  double median_z = 0;
  double gsd = render::kDefaultViewGsdM;
  if (truth) {
    scene.emplace(synth::LoadTruthScene(a.truth));
    epsg = scene->utm_epsg;
    origin = scene->origin_utm_h;
    const double h = scene->scene.half_aoi();
    lo = Eigen::Vector3d(-h, -h, scene->scene.height.min_height());
    hi = Eigen::Vector3d(h, h, scene->scene.height.max_height());
    const auto& hf = scene->scene.height;
    std::vector<float> z;
    for (int iy = 0; iy < hf.ny(); ++iy)
      for (int ix = 0; ix < hf.nx(); ++ix) {
        const double x = hf.x0() + (ix + 0.5) * hf.cell(), y = hf.y0() + (iy + 0.5) * hf.cell();
        if (std::abs(x) <= h && std::abs(y) <= h) z.push_back(hf.at(ix, iy));
      }
    std::nth_element(z.begin(), z.begin() + std::ptrdiff_t(z.size() / 2), z.end());
    median_z = z.empty() ? 0.0 : z[z.size() / 2];
  } else {
    if (!fs::is_regular_file(a.model)) FailFile(a.model, "no model file");
    model.emplace(io::ReadModelHdf5(a.model));
    epsg = model->utm_epsg;
    origin = model->origin_utm_h;
    SATSPLAT_CHECK(model->surfels.size() > 0, "render: {} has no surfels", a.model);
    const fs::path views_json = fs::path(a.model).parent_path() / "views.json";
    if (fs::is_regular_file(views_json)) stored_views.emplace(render::ReadStoredViews(views_json));
    if (!a.image.empty() && !stored_views) {
      FailFile(views_json.string(), "--image needs the tile job's views.json beside the model");
    }
    if (stored_views) {
      lo = stored_views->box_min;
      hi = stored_views->box_max;
    } else {
      lo = model->surfels.means_in_tile.colwise().minCoeff().transpose().cast<double>();
      hi = model->surfels.means_in_tile.colwise().maxCoeff().transpose().cast<double>();
    }
    std::vector<float> z(std::size_t(model->surfels.size()));
    for (int i = 0; i < model->surfels.size(); ++i) z[std::size_t(i)] = model->surfels.means_in_tile(i, 2);
    std::nth_element(z.begin(), z.begin() + std::ptrdiff_t(z.size() / 2), z.end());
    median_z = z[z.size() / 2];
    // The image formation the model was trained with (its config attribute; a mosaic's model has none).
    const auto cfg_it = model->attributes.find("config");
    if (cfg_it != model->attributes.end()) {
      const fs::path tmp = fs::temp_directory_path() / fmt::format("satsplat_render_config_{}.toml", ::getpid());
      WriteTextAtomically(tmp, cfg_it->second);
      jobs::JobConfig cfg;
      try {
        cfg.LoadToml(tmp);
      } catch (...) {
        fs::remove(tmp);
        throw;
      }
      fs::remove(tmp);
      settings.formation = optim::ImageFormationOptionsOf(cfg.optimise);
      settings.sun_margin_factor = cfg.optimise.sun_margin_factor;
      model_shadows = cfg.optimise.shadows;
    }
  }
  const auto zone = geo::UtmZoneOfEpsg(epsg);
  if (!zone) Fail("render: {} names EPSG {}, not a UTM zone", truth ? a.truth : a.model, epsg);
  const geo::TileFrame frame(*zone, origin);

  if (!a.gsd.empty()) {
    gsd = ParseOne(a.gsd, "--gsd");
    if (!(gsd > 0)) Fail("render: --gsd must be positive, got {}", a.gsd);
  }
  Eigen::Vector3d target(0.5 * (lo.x() + hi.x()), 0.5 * (lo.y() + hi.y()), median_z);
  if (!a.target.empty()) {
    const bool with_h = std::count(a.target.begin(), a.target.end(), ',') == 2;
    const std::vector<double> t = ParseNumbers(a.target, with_h ? 3 : 2, "--target");
    target.x() = t[0] - origin.x();
    target.y() = t[1] - origin.y();
    if (with_h) target.z() = t[2] - origin.z();
  }
  int width = std::max(1, int(std::ceil((hi.x() - lo.x()) / gsd))),
      height = std::max(1, int(std::ceil((hi.y() - lo.y()) / gsd)));
  if (!a.size.empty()) {
    const bool two = a.size.find(',') != std::string::npos;
    const std::vector<double> s = ParseNumbers(a.size, two ? 2 : 1, "--size");
    width = int(s[0]);
    height = int(two ? s[1] : s[0]);
    if (width < 1 || height < 1 || width != s[0] || height != (two ? s[1] : s[0])) {
      Fail("render: --size '{}' needs whole positive pixel counts", a.size);
    }
  }

  // The sun, at the target.
  std::optional<Eigen::Vector3d> sun;
  json sun_json = nullptr;
  const Eigen::Vector3d lonlat = frame.LonLatHFromTile(target);
  const double convergence = frame.MeridianConvergenceDeg(lonlat.x(), lonlat.y());
  if (!a.sun.empty() || !a.sun_time.empty()) {
    double az = 0, el = 0;
    if (!a.sun.empty()) {
      const std::vector<double> s = ParseNumbers(a.sun, 2, "--sun");
      az = s[0], el = s[1];
    } else {
      const std::optional<UtcTime> t = ParseUtcTime(a.sun_time);
      if (!t) Fail("render: --sun-time '{}' is not a UTC date and time (2019-06-01T16:00:00)", a.sun_time);
      const geo::SolarPosition p = geo::ComputeSolarPosition(*t, lonlat.x(), lonlat.y(), lonlat.z());
      az = p.azimuth_deg, el = p.elevation_deg;
    }
    if (!(el > 0 && el <= 90) || !std::isfinite(az)) {
      Fail("render: the sun must be above the horizon (azimuth {:.2f}, elevation {:.2f} deg)", az, el);
    }
    sun = geo::SunDirection(az - convergence, el);
    sun_json = {{"azimuth_deg", az}, {"elevation_deg", el}};
  }

  // Radiometry of novel views.
  splat::Radiometry novel_rad;
  if (model && a.radiometry == "mean" && !model->radiometry.empty()) {
    novel_rad.gain.setZero(), novel_rad.bias.setZero(), novel_rad.ambient.setZero();
    for (const auto& r : model->radiometry) {
      novel_rad.gain += r.gain, novel_rad.bias += r.bias, novel_rad.ambient += r.ambient;
    }
    const double n = double(model->radiometry.size());
    novel_rad.gain /= n, novel_rad.bias /= n, novel_rad.ambient /= n;
  }

  // The views.
  std::vector<PlannedView> planned;
  // The truth of --cameras views is clipped to the box of the model that rendered them (frame coordinates).
  std::optional<std::pair<Eigen::Vector3d, Eigen::Vector3d>> clip_box;
  if (!a.cameras.empty()) {
    // An earlier render's cameras (its frame's W, b), moved into this frame: p_file = p + (origin - origin_file).
    try {
      const json j = json::parse(ReadTextFile(a.cameras));
      if (j.at("format").get<std::string>() != "satsplat-render" || j.at("version").get<int>() != 1) {
        FailFile(a.cameras, "not a satsplat-render file of version 1");
      }
      if (j.at("utm_epsg").get<int>() != epsg) {
        FailFile(a.cameras, "its cameras are in EPSG {}, the views here in EPSG {}", j.at("utm_epsg").get<int>(),
                 epsg);
      }
      Eigen::Vector3d file_origin;
      for (int k = 0; k < 3; ++k) file_origin[k] = j.at("origin_utm_h").at(k).get<double>();
      for (const json& v : j.at("views")) {
        PlannedView p;
        p.name = v.at("name").get<std::string>();
        p.camera.width = v.at("width").get<int>();
        p.camera.height = v.at("height").get<int>();
        for (int r = 0; r < 2; ++r) {
          for (int c = 0; c < 3; ++c) p.camera.W(r, c) = v.at("W").at(r).at(c).get<double>();
          p.camera.b[r] = v.at("b").at(r).get<double>();
        }
        p.camera = splat::MovedToFrame(p.camera, file_origin, origin);
        if (v.contains("elevation_deg")) {
          p.angles = render::ViewAngles{v.at("azimuth_deg").get<double>(), v.at("elevation_deg").get<double>(),
                                        v.at("zoom").get<double>()};
        }
        if (v.contains("sun_dir_in_tile")) {
          p.sun_dir = Eigen::Vector3d(v.at("sun_dir_in_tile").at(0).get<double>(),
                                      v.at("sun_dir_in_tile").at(1).get<double>(),
                                      v.at("sun_dir_in_tile").at(2).get<double>());
        }
        p.radiometry = novel_rad;
        planned.push_back(p);
      }
      sun_json = j.at("sun");
      for (int k = 0; k < 3; ++k) target[k] = j.at("target_utm_h").at(k).get<double>() - origin[k];
      if (truth && j.contains("box_utm_h") && !j.at("truth").get<bool>()) {
        Eigen::Vector3d bmin, bmax;
        for (int k = 0; k < 3; ++k) {
          bmin[k] = j.at("box_utm_h").at("min").at(k).get<double>() - origin[k];
          bmax[k] = j.at("box_utm_h").at("max").at(k).get<double>() - origin[k];
        }
        clip_box.emplace(bmin, bmax);
        lo = bmin, hi = bmax;
      }
      gsd = j.at("gsd_m").get<double>();
    } catch (const json::exception& e) {
      FailFile(a.cameras, "malformed render file: {}", e.what());
    }
    if (planned.empty()) FailFile(a.cameras, "lists no views");
  } else if (!a.image.empty()) {
    const auto& names = model->image_names;
    const auto it = std::find(names.begin(), names.end(), a.image);
    if (it == names.end()) Fail("render: {} has no training image '{}'", a.model, a.image);
    const std::size_t i = std::size_t(it - names.begin());
    const render::StoredView* sv = nullptr;
    for (const auto& v : stored_views->views) sv = v.name == a.image ? &v : sv;
    if (!sv) Fail("render: views.json beside {} has no view '{}'", a.model, a.image);
    PlannedView p;
    p.name = a.image;
    p.camera = sv->camera;
    p.camera.b += model->camera_offsets_px[i];
    p.radiometry = model->radiometry[i];
    p.sun_dir = sun ? sun : (model_shadows ? std::optional<Eigen::Vector3d>(sv->sun_dir_in_tile) : std::nullopt);
    planned.push_back(p);
  } else {
    std::vector<render::ViewAngles> angles;
    const render::ViewAngles base = a.view.empty() ? render::ViewAngles{} : ParseView(a.view);
    if (a.orbit > 0) {
      angles = render::OrbitViews(a.orbit, ParseOne(a.elevation, "--elevation"), base.zoom, base.azimuth_deg);
    } else if (a.zoom_steps > 0) {
      angles = render::ZoomSteps(base, a.zoom_steps);
    } else {
      angles = {base};
    }
    for (std::size_t k = 0; k < angles.size(); ++k) {
      PlannedView p;
      p.name = fmt::format("view_{:03d}", k);
      p.angles = angles[k];
      p.camera = render::ViewCamera(target, angles[k], gsd, width, height);
      p.sun_dir = sun;
      p.radiometry = novel_rad;
      planned.push_back(p);
    }
  }

  // Render into a folder beside --out, then rename it.
  const fs::path out = fs::absolute(a.out).lexically_normal();
  const fs::path tmp = out.parent_path() / fmt::format(".{}.partial-{}", out.filename().string(), ::getpid());
  fs::create_directories(tmp);
  json views = json::array();
  try {
    for (const PlannedView& p : planned) {
      const auto t0 = std::chrono::steady_clock::now();
      splat::Image<float> rgb, altitude, alpha;
      std::optional<double> valid_fraction;
      if (truth) {
        synth::TruthViewOptions to;
        to.sun_dir_in_tile = p.sun_dir;
        synth::TruthView tv = synth::RenderTruthView(scene->scene, p.camera, to);
        rgb = std::move(tv.rgb);
        altitude = std::move(tv.altitude);
        alpha = splat::Image<float>(1, p.camera.height, p.camera.width, 1.0f);
        if (clip_box) {
          alpha = render::InsideBoxMask(p.camera, altitude, clip_box->first, clip_box->second);
          double n = 0;
          for (float x : alpha.data) n += x;
          valid_fraction = n / double(alpha.data.size());
        }
      } else {
        render::ViewLighting light{p.sun_dir, p.radiometry};
        settings.formation.backend = backend;
        render::RenderedModelView v = render::RenderModelView(model->surfels, p.camera, light, settings);
        rgb = std::move(v.rgb), altitude = std::move(v.altitude), alpha = std::move(v.alpha);
      }
      render::WriteViewPng(tmp / (p.name + ".png"), rgb, clip_box ? &alpha : nullptr);
      const bool ortho = p.angles && p.angles->elevation_deg == 90;
      if (ortho) {
        // In a folder of their own, so that `eval images --pred DIR` pairs only the PNGs.
        fs::create_directories(tmp / "altitude");
        render::WriteOrthoAltitude(tmp / "altitude" / (p.name + ".tif"), p.camera, altitude, alpha, epsg, origin);
      }
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      json v = {{"name", p.name},
                {"png", p.name + ".png"},
                {"altitude_tif", ortho ? json("altitude/" + p.name + ".tif") : json(nullptr)},
                {"width", p.camera.width},
                {"height", p.camera.height},
                {"W",
                 {{p.camera.W(0, 0), p.camera.W(0, 1), p.camera.W(0, 2)},
                  {p.camera.W(1, 0), p.camera.W(1, 1), p.camera.W(1, 2)}}},
                {"b", {p.camera.b.x(), p.camera.b.y()}},
                {"seconds", seconds}};
      if (p.angles) {
        v["azimuth_deg"] = p.angles->azimuth_deg;
        v["elevation_deg"] = p.angles->elevation_deg;
        v["zoom"] = p.angles->zoom;
      }
      if (p.sun_dir) v["sun_dir_in_tile"] = {p.sun_dir->x(), p.sun_dir->y(), p.sun_dir->z()};
      if (valid_fraction) v["inside_box_fraction"] = *valid_fraction;
      views.push_back(v);
      std::cout << fmt::format("render: {} {}x{} px in {:.2f} s\n", p.name, p.camera.width, p.camera.height,
                               seconds);
    }
    const json report = {
        {"format", "satsplat-render"},
        {"version", 1},
        {"source", truth ? fs::absolute(a.truth).string() : fs::absolute(a.model).string()},
        {"truth", truth},
        {"utm_epsg", epsg},
        {"origin_utm_h", {origin.x(), origin.y(), origin.z()}},
        {"target_utm_h", {target.x() + origin.x(), target.y() + origin.y(), target.z() + origin.z()}},
        {"gsd_m", gsd},
        {"sun", sun_json},
        // The extent the views show: the model's tile box, the truth scene's, or the box the truth is clipped to.
        {"box_utm_h",
         {{"min", {lo.x() + origin.x(), lo.y() + origin.y(), lo.z() + origin.z()}},
          {"max", {hi.x() + origin.x(), hi.y() + origin.y(), hi.z() + origin.z()}}}},
        {"clipped_to_box", clip_box.has_value()},
        {"png_stretch", "byte = round(255 clamp(v, 0, 1)), v in digital number / 255"},
        {"views", views}};
    WriteTextAtomically(tmp / "render.json", report.dump(2) + "\n");
    if (fs::exists(out)) fs::remove(out);  // the empty folder the caller made
    fs::rename(tmp, out);
  } catch (...) {
    std::error_code ec;
    fs::remove_all(tmp, ec);
    throw;
  }
}

void RegisterRenderCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("render", "Render novel, zoomed or training views of a model (or the truth)");
  auto a = std::make_shared<RenderArgs>();
  cmd->add_option("model", a->model, "A tile's or a mosaic's model.h5");
  cmd->add_option("--truth", a->truth, "A synthetic dataset (satsplat synth): render its true scene instead");
  cmd->add_option("--out", a->out, "Output folder (must not exist, or be empty)");
  cmd->add_option("--view", a->view, "AZ,EL,ZOOM: azimuth and elevation (0, 90] in degrees, zoom > 0");
  cmd->add_option("--target", a->target, "E,N[,H]: UTM easting, northing (and ellipsoidal height) looked at");
  cmd->add_option("--orbit", a->orbit, "N views around the target at --elevation (azimuth 360 k / N)");
  cmd->add_option("--elevation", a->elevation, "Elevation of the orbit, degrees in (0, 90]");
  cmd->add_option("--zoom-steps", a->zoom_steps, "K views zooming from 1 to the --view's zoom (geometric)");
  cmd->add_option("--sun", a->sun, "AZ,EL: sun azimuth (clockwise from north) and elevation, degrees");
  cmd->add_option("--sun-time", a->sun_time, "UTC date and time of the sun (2019-06-01T16:00:00), at the target");
  cmd->add_option("--image", a->image, "A training image's own camera, radiometry and sun (views.json)");
  cmd->add_option("--size", a->size, "W[,H] pixels (default: the extent at --gsd)");
  cmd->add_option("--backend", a->backend,
                  "Where the model's renders run: auto (default), cpu or cuda (compute.backend)");
  cmd->add_option("--gsd", a->gsd, "Metres per pixel at zoom 1 (default 0.5)");
  cmd->add_option("--radiometry", a->radiometry, "Novel views: mean (of the training images) or identity");
  cmd->add_option("--cameras", a->cameras,
                  "render.json of an earlier render: the same views (cameras, sun), e.g. a model's for --truth "
                  "(the truth is then clipped to the model's box: pixels that see the scene outside the model's "
                  "tile are transparent in the PNGs, and `eval images` leaves them out)");
  cmd->add_option("--tile-px", a->tile_px, "Render in tiles of this many pixels (0: one shot)");
  cmd->callback([a] { RunRender(*a); });
}

}  // namespace satsplat::cli
