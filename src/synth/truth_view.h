#pragma once
// Truth views of a synthetic scene: the true surface (no cars, no sensor noise) ray-cast through any affine camera
// under any sun, with the paper's image formation and the true albedo, R = albedo (lit + L_a (1 - lit)). They
// stand in for the oblique reference imagery that real benchmarks take from elsewhere, so that novel views of a
// model have a reference on every preset (`satsplat render --truth`). With a training image's gain, bias, ambient
// and sun it is that image without its cars and noise: R = (gain albedo + bias) (lit + L_a (1 - lit)).

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include "splat/camera.h"
#include "splat/surfels.h"
#include "synth/scene.h"

namespace satsplat::synth {

// Ambient light L_a of truth views: 0.35, the middle of the range synth draws per date (U(0.25, 0.45)).
inline constexpr double kTruthAmbient = 0.35;

struct TruthViewOptions {
  std::optional<Eigen::Vector3d> sun_dir_in_tile;  // towards the sun, scene frame; none: everything lit
  double ambient = kTruthAmbient;
  Eigen::Vector3d gain = Eigen::Vector3d::Ones();  // per channel (synth's per-image gain); truth views: 1
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();  // truth views: 0
  double winter = 0;                               // 0: high summer (synth/render.h ViewConditions::winter)
  int samples_per_axis = 2;                        // n x n rays per pixel (box filter), as the presets' images
};

struct TruthView {
  splat::Image<float> rgb;       // 3 x H x W, the images' scale (digital number / 255), not quantised
  splat::Image<float> altitude;  // 1 x H x W, scene-frame z of the first surface (mean over the pixel's rays)
};

// Renders the true scene through `camera` (its pixels over the scene frame). Each ray starts above the highest
// column on the line W p + b = pixel and runs along the camera's viewing direction.
TruthView RenderTruthView(const Scene& scene, const splat::AffineCamera& camera, const TruthViewOptions& options);

// A synthetic dataset's scene, regenerated from its synth_truth.json (preset and seed), with its frame.
struct TruthScene {
  Scene scene;
  int utm_epsg = 0;
  Eigen::Vector3d origin_utm_h = Eigen::Vector3d::Zero();  // the scene frame's origin (E, N, h)
  double site_lon_deg = 0, site_lat_deg = 0;
  double mean_gsd_m = 0;  // of its images
};
// FileError naming synth_truth.json when `dir` has none, or it is of another format or version or malformed.
TruthScene LoadTruthScene(const std::filesystem::path& dir);

}  // namespace satsplat::synth
