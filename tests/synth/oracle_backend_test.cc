// The oracle worker backend: the truth for the request's pseudo view, in the render's colours.

#include "synth/oracle_backend.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>

#include "geo/affine.h"
#include "geo/sun.h"
#include "synth_scene.h"
#include "test_util.h"
#include "util/error.h"
#include "worker/files.h"

namespace satsplat::synth {
namespace {

using nlohmann::json;

// A nadir-ish novel view over the scene centre and the request line that carries it, in a frame whose origin is
// `origin` (the scene's, or a tile's elsewhere in the same zone).
struct OracleCase {
  splat::AffineCamera camera_in_scene;
  Eigen::Vector3d sun_dir;
};

OracleCase MakeCase() {
  OracleCase c;
  c.camera_in_scene = geo::NovelCamera(Eigen::Vector3d(0, 0, 10), 30.0, 70.0, 2.0, 2.0, 48, 40);
  c.sun_dir = geo::SunDirection(135.0, 50.0);
  return c;
}

std::string RequestLine(const OracleCase& c, int epsg, const Eigen::Vector3d& frame_origin,
                        const Eigen::Vector3d& scene_origin) {
  const splat::AffineCamera cam = splat::MovedToFrame(c.camera_in_scene, scene_origin, frame_origin);
  json view = {
      {"camera",
       {{"W", {cam.W(0, 0), cam.W(0, 1), cam.W(0, 2), cam.W(1, 0), cam.W(1, 1), cam.W(1, 2)}},
        {"b", {cam.b.x(), cam.b.y()}},
        {"width", cam.width},
        {"height", cam.height}}},
      {"sun", {{"dir_in_tile", {c.sun_dir.x(), c.sun_dir.y(), c.sun_dir.z()}}}},
      {"frame", {{"utm_epsg", epsg}, {"origin_utm_h", {frame_origin.x(), frame_origin.y(), frame_origin.z()}}}}};
  return json{{"id", 1}, {"op", "refine"}, {"view", view}}.dump();
}

const testing::SynthScene& Scene() {
  static const testing::SynthScene s = testing::MakeSynthScene("oracle", "tiny", 5);
  return s;
}

// The render the worker would get: here the truth itself in another colour space (a C truth + c per channel),
// with a hole; the oracle must give back that colour space exactly where the fit holds.
io::Image ColourShifted(const TruthView& tv) {
  io::Image in(tv.rgb.width, tv.rgb.height, worker::kRgbAlphaBands);
  const double a[3] = {0.8, 1.1, 0.6}, c[3] = {0.1, -0.05, 0.2};
  for (int ch = 0; ch < 3; ++ch) {
    for (int r = 0; r < in.height; ++r) {
      for (int col = 0; col < in.width; ++col) in.at(ch, r, col) = float(a[ch] * tv.rgb.at(ch, r, col) + c[ch]);
    }
  }
  for (int r = 0; r < in.height; ++r) {
    for (int col = 0; col < in.width; ++col) in.at(3, r, col) = (r < 5 && col < 5) ? 0.0f : 1.0f;  // a hole
  }
  return in;
}

TEST(OracleBackend, ReturnsTheTruthInTheRendersColoursWhateverTheRequestsFrame) {
  const TruthScene truth = LoadTruthScene(Scene().dir);
  const OracleCase c = MakeCase();
  TruthViewOptions to;
  to.sun_dir_in_tile = c.sun_dir;
  const TruthView tv = RenderTruthView(truth.scene, c.camera_in_scene, to);
  io::Image in = ColourShifted(tv);
  for (int r = 0; r < 5; ++r) {
    for (int col = 0; col < 5; ++col) in.at(0, r, col) = 7.0f;  // garbage under the hole: ignored by the fit
  }
  worker::BackendOptions o;
  o.model_dir = Scene().dir.string();
  OracleBackend oracle(o);
  // The request in the scene's own frame and in a tile frame 40 m east, 25 m south and 3 m up: the same view.
  for (const Eigen::Vector3d& shift : {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(40, -25, 3)}) {
    worker::Request req;
    req.line = RequestLine(c, truth.utm_epsg, truth.origin_utm_h + shift, truth.origin_utm_h);
    const io::Image out = oracle.Refine(in, req);
    ASSERT_EQ(out.bands, 3);
    ASSERT_EQ(out.width, in.width);
    ASSERT_EQ(out.height, in.height);
    double worst = 0;
    for (int ch = 0; ch < 3; ++ch) {
      for (int r = 0; r < in.height; ++r) {
        for (int col = 0; col < in.width; ++col) {
          if (in.at(3, r, col) < worker::kHoleAlpha) continue;
          const double want = std::clamp(double(in.at(ch, r, col)), 0.0, 1.0);
          worst = std::max(worst, std::abs(out.at(ch, r, col) - want));
        }
      }
    }
    EXPECT_LT(worst, 1e-4) << "frame shift " << shift.transpose();
  }
}

// A render that lacks the truth's detail and is a pixel off (a 5 px box blur of the truth shifted by one pixel,
// in another colour space): the fit must find the colour space's gains, where the least-squares gain (computed
// here as the reference it replaced) shrinks them by the images' correlation, taking contrast from the targets.
TEST(OracleBackend, TheColourFitKeepsTheTruthsContrastWhereTheRenderIsBlurredAndOffByAPixel) {
  const int w = 96, h = 80;
  splat::Image<float> truth(3, h, w);
  std::uint64_t state = 12345;
  auto uniform = [&state] {
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    return double(state >> 11) / double(1ULL << 53);
  };
  for (int ch = 0; ch < 3; ++ch) {
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) {
        truth.at(ch, r, c) =
            float(0.5 + 0.25 * std::sin(0.11 * c + 0.7 * ch) * std::cos(0.09 * r) + 0.2 * (uniform() - 0.5));
      }
    }
  }
  const double gain[3] = {0.8, 1.1, 0.6}, offset[3] = {0.1, -0.05, 0.2};
  io::Image render(w, h, worker::kRgbAlphaBands);
  for (int ch = 0; ch < 3; ++ch) {
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) {
        double sum = 0;
        int n = 0;
        for (int dr = -2; dr <= 2; ++dr) {
          for (int dc = -2; dc <= 2; ++dc) {
            const int rr = std::clamp(r + dr, 0, h - 1), cc = std::clamp(c + 1 + dc, 0, w - 1);
            sum += truth.at(ch, rr, cc), ++n;
          }
        }
        render.at(ch, r, c) = float(gain[ch] * sum / n + offset[ch]);
        render.at(3, r, c) = (r < 20 && c < 30) ? 0.0f : 1.0f;  // a hole
      }
    }
  }
  const ColourMap map = FitRenderColours(render, truth);
  for (int ch = 0; ch < 3; ++ch) {
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) {
        if (render.at(3, r, c) < worker::kHoleAlpha) continue;
        const double x = truth.at(ch, r, c), y = render.at(ch, r, c);
        n += 1, sx += x, sy += y, sxx += x * x, sxy += x * y;
      }
    }
    const double least_squares = (sxy - sx * sy / n) / (sxx - sx * sx / n);
    EXPECT_LT(least_squares, 0.85 * gain[ch]) << "channel " << ch << ": the case must decorrelate the images";
    EXPECT_NEAR(map.gain[ch], gain[ch], 0.05 * gain[ch]) << "channel " << ch;
    EXPECT_NEAR(map.offset[ch], offset[ch], 0.03) << "channel " << ch;
  }
  // Too few covered pixels: the identity.
  io::Image empty = render;
  for (int r = 0; r < h; ++r) {
    for (int c = 0; c < w; ++c) empty.at(3, r, c) = (r == 0 && c < kOracleMinFitPixels - 1) ? 1.0f : 0.0f;
  }
  const ColourMap none = FitRenderColours(empty, truth);
  EXPECT_EQ(none.gain[1], 1.0);
  EXPECT_EQ(none.offset[1], 0.0);
}

TEST(OracleBackend, RequestsItCannotAnswerAreErrorsNamingWhy) {
  const TruthScene truth = LoadTruthScene(Scene().dir);
  worker::BackendOptions o;
  o.model_dir = Scene().dir.string();
  OracleBackend oracle(o);
  const OracleCase c = MakeCase();
  const io::Image in(48, 40, 4, 0.5f);
  worker::Request req;
  req.line = json{{"id", 1}, {"op", "refine"}}.dump();
  EXPECT_NE(testing::AnyErrorOf([&] { oracle.Refine(in, req); }).find("has no \"view\""), std::string::npos);
  req.line = RequestLine(c, truth.utm_epsg + 1, truth.origin_utm_h, truth.origin_utm_h);
  EXPECT_NE(testing::AnyErrorOf([&] {
              oracle.Refine(in, req);
            }).find("the scene in EPSG " + std::to_string(truth.utm_epsg)),
            std::string::npos);
  const io::Image wrong(20, 20, 4, 0.5f);
  req.line = RequestLine(c, truth.utm_epsg, truth.origin_utm_h, truth.origin_utm_h);
  EXPECT_NE(testing::AnyErrorOf([&] { oracle.Refine(wrong, req); }).find("the view's camera 48x40"),
            std::string::npos);
  worker::BackendOptions none;
  EXPECT_NE(testing::AnyErrorOf([&] { OracleBackend bad(none); }).find("--model"), std::string::npos);
}

}  // namespace
}  // namespace satsplat::synth
