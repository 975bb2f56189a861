#include "synth/oracle_backend.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "splat/camera.h"
#include "util/error.h"
#include "worker/files.h"

namespace satsplat::synth {
namespace {

using nlohmann::json;

// The request's pseudo view, read from its line.
struct OracleView {
  splat::AffineCamera camera;  // tile frame
  Eigen::Vector3d sun_dir = Eigen::Vector3d::UnitZ();
  int utm_epsg = 0;
  Eigen::Vector3d origin_utm_h = Eigen::Vector3d::Zero();
};

OracleView ParseView(const std::string& line) {
  const json j = json::parse(line, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object() || !j.contains("view") || !j["view"].is_object()) {
    Fail("oracle: the refine request has no \"view\" (camera, sun, frame); the oracle renders the truth for it");
  }
  const json& v = j["view"];
  OracleView out;
  try {
    const json& c = v.at("camera");
    for (int k = 0; k < 6; ++k) out.camera.W(k / 3, k % 3) = c.at("W").at(k).get<double>();
    for (int k = 0; k < 2; ++k) out.camera.b[k] = c.at("b").at(k).get<double>();
    out.camera.width = c.at("width").get<int>();
    out.camera.height = c.at("height").get<int>();
    for (int k = 0; k < 3; ++k) out.sun_dir[k] = v.at("sun").at("dir_in_tile").at(k).get<double>();
    out.utm_epsg = v.at("frame").at("utm_epsg").get<int>();
    for (int k = 0; k < 3; ++k) out.origin_utm_h[k] = v.at("frame").at("origin_utm_h").at(k).get<double>();
  } catch (const json::exception& e) {
    Fail("oracle: the request's view lacks a field or has one of the wrong type: {}", e.what());
  }
  try {
    out.camera.Check();
  } catch (const std::invalid_argument& e) {
    Fail("oracle: the request's camera is not usable: {}", e.what());
  }
  return out;
}

TruthScene LoadOracleScene(const worker::BackendOptions& options) {
  if (options.model_dir.empty())
    Fail("oracle: --model must name the synthetic dataset's folder (synth_truth.json)");
  return LoadTruthScene(options.model_dir);
}

}  // namespace

OracleBackend::OracleBackend(const worker::BackendOptions& options) : truth_(LoadOracleScene(options)) {}

io::Image OracleBackend::Refine(const io::Image& input, const worker::Request& request) {
  const OracleView v = ParseView(request.line);
  if (v.utm_epsg != truth_.utm_epsg) {
    Fail("oracle: the view's frame is in EPSG {}, the scene in EPSG {}", v.utm_epsg, truth_.utm_epsg);
  }
  if (input.width != v.camera.width || input.height != v.camera.height) {
    Fail("oracle: the input is {}x{}, the view's camera {}x{}", input.width, input.height, v.camera.width,
         v.camera.height);
  }
  TruthViewOptions to;
  to.sun_dir_in_tile = v.sun_dir;  // the tile and scene frames share their axes (UTM grid, height)
  const TruthView tv =
      RenderTruthView(truth_.scene, splat::MovedToFrame(v.camera, v.origin_utm_h, truth_.origin_utm_h), to);
  // Per channel, the least-squares a, c of input ~ a truth + c over the covered pixels.
  const int w = input.width, h = input.height;
  const bool has_alpha = input.bands >= worker::kRgbAlphaBands;
  io::Image out(w, h, worker::kRgbBands);
  for (int ch = 0; ch < worker::kRgbBands; ++ch) {
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) {
        const float y = input.at(std::min(ch, input.bands - 1), r, c);
        if ((has_alpha && !(input.at(3, r, c) >= worker::kHoleAlpha)) || !std::isfinite(y)) continue;
        const double x = tv.rgb.at(ch, r, c);
        n += 1, sx += x, sy += y, sxx += x * x, sxy += x * y;
      }
    }
    double a = 1, off = 0;
    const double var = n > 0 ? sxx - sx * sx / n : 0;
    if (n >= kOracleMinFitPixels && var > 1e-12) {
      a = (sxy - sx * sy / n) / var;
      off = (sy - a * sx) / n;
    }
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) {
        out.at(ch, r, c) = float(std::clamp(a * tv.rgb.at(ch, r, c) + off, 0.0, 1.0));
      }
    }
  }
  return out;
}

void AddOracleBackend(worker::BackendRegistry* registry) {
  registry->Add(
      "oracle",
      "the synthetic scene's true view for the request's pseudo view, in the render's colours (test-only; "
      "--model: the synth dataset folder)",
      [](const worker::BackendOptions& o) { return std::make_unique<OracleBackend>(o); });
}

}  // namespace satsplat::synth
