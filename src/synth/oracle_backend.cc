#include "synth/oracle_backend.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>
#include <vector>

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

// Means of (truth, render) over the blocks of `block` px a side that are at least half covered, for one channel.
struct BlockSamples {
  std::vector<double> truth, render;
  int covered_pixels = 0;  // over all blocks, kept or not
};

BlockSamples SampleBlocks(const io::Image& render, const splat::Image<float>& truth, int ch, int block) {
  const bool has_alpha = render.bands >= worker::kRgbAlphaBands;
  BlockSamples s;
  for (int r0 = 0; r0 < render.height; r0 += block) {
    for (int c0 = 0; c0 < render.width; c0 += block) {
      const int r1 = std::min(render.height, r0 + block), c1 = std::min(render.width, c0 + block);
      double n = 0, sx = 0, sy = 0;
      for (int r = r0; r < r1; ++r) {
        for (int c = c0; c < c1; ++c) {
          const float y = render.at(std::min(ch, render.bands - 1), r, c);
          if ((has_alpha && !(render.at(3, r, c) >= worker::kHoleAlpha)) || !std::isfinite(y)) continue;
          n += 1, sx += truth.at(ch, r, c), sy += y;
        }
      }
      s.covered_pixels += int(n);
      if (n > 0 && 2 * n >= double((r1 - r0) * (c1 - c0))) {
        s.truth.push_back(sx / n);
        s.render.push_back(sy / n);
      }
    }
  }
  return s;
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
  const ColourMap map = FitRenderColours(input, tv.rgb);
  io::Image out(input.width, input.height, worker::kRgbBands);
  for (int ch = 0; ch < worker::kRgbBands; ++ch) {
    for (int r = 0; r < input.height; ++r) {
      for (int c = 0; c < input.width; ++c) {
        out.at(ch, r, c) = float(std::clamp(map.gain[ch] * tv.rgb.at(ch, r, c) + map.offset[ch], 0.0, 1.0));
      }
    }
  }
  return out;
}

ColourMap FitRenderColours(const io::Image& render, const splat::Image<float>& truth) {
  if (render.width != truth.width || render.height != truth.height || truth.channels < worker::kRgbBands) {
    Fail("oracle: the colour fit needs a render and a truth of one size with 3 bands ({}x{}, {}x{}x{})",
         render.width, render.height, truth.width, truth.height, truth.channels);
  }
  ColourMap map;
  for (int ch = 0; ch < worker::kRgbBands; ++ch) {
    BlockSamples s = SampleBlocks(render, truth, ch, kOracleFitBlockPx);
    if (s.covered_pixels < kOracleMinFitPixels) continue;
    if (int(s.truth.size()) < kOracleMinFitBlocks) s = SampleBlocks(render, truth, ch, 1);
    const double n = double(s.truth.size());
    double mx = 0, my = 0;
    for (std::size_t k = 0; k < s.truth.size(); ++k) mx += s.truth[k], my += s.render[k];
    mx /= n, my /= n;
    double vxx = 0, vyy = 0, vxy = 0;
    for (std::size_t k = 0; k < s.truth.size(); ++k) {
      const double dx = s.truth[k] - mx, dy = s.render[k] - my;
      vxx += dx * dx, vyy += dy * dy, vxy += dx * dy;
    }
    if (!(vxx > 1e-12 * n)) continue;
    map.gain[ch] = std::copysign(std::sqrt(vyy / vxx), vxy);
    map.offset[ch] = my - map.gain[ch] * mx;
  }
  return map;
}

void AddOracleBackend(worker::BackendRegistry* registry) {
  registry->Add(
      "oracle",
      "the synthetic scene's true view for the request's pseudo view, in the render's colours (test-only; "
      "--model: the synth dataset folder)",
      [](const worker::BackendOptions& o) { return std::make_unique<OracleBackend>(o); });
}

}  // namespace satsplat::synth
