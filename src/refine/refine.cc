#include "refine/refine.h"

#include <algorithm>
#include <cmath>

#include "geo/sun.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::refine {
namespace {
constexpr int kMaxPseudoViews = 100000;
constexpr int kMaxIterations = 1 << 30;
constexpr double kMaxLearningRate = 10.0;
constexpr double kMaxMixRatio = 1000.0;
}  // namespace

void RefineOptions::Check() const {
  SATSPLAT_CHECK_OPTION_RANGE(cycles, 0, kMaxCycles);
  SATSPLAT_CHECK_OPTION_RANGE(iterations, 0, kMaxIterations);
  SATSPLAT_CHECK_OPTION_RANGE(pseudo_views, 1, kMaxPseudoViews);
  SATSPLAT_CHECK_OPTION_RANGE(request_timeout_s, 1.0, worker::kMaxRequestTimeoutSeconds);
  SATSPLAT_CHECK_OPTION_RANGE(mix_ratio, 0.0, kMaxMixRatio);
  SATSPLAT_CHECK_OPTION(!colour_reference.empty(), colour_reference, "must be \"mean\" or an image's name");
  SATSPLAT_CHECK_OPTION_RANGE(lr_means, 0.0, kMaxLearningRate);
  if (densify_start < 0 || densify_start > kMaxIterations) {
    throw OptionError("densification.start",
                      fmt::format("must be in [0, {}], got {}", kMaxIterations, densify_start));
  }
  if (densify_every < 1 || densify_every > kMaxIterations) {
    throw OptionError("densification.every",
                      fmt::format("must be in [1, {}], got {}", kMaxIterations, densify_every));
  }
  sampler.Check();  // flat: the sampler's keys are refine.zoom_min, not refine.sampler.zoom_min
}

optim::OptimiseOptions CycleOptions(const optim::OptimiseOptions& geometric, const RefineOptions& r) {
  optim::OptimiseOptions o = geometric;
  o.iterations = r.iterations;
  o.depth_prior = false;   // paper: "Monocular depth supervision and shadow entropy were disabled"
  o.weights.shadow = 0.0;  // the shadow entropy term
  o.lr.means = r.lr_means;
  o.densification.start = r.densify_start;
  o.densification.every = r.densify_every;
  o.densification.stop = std::max(r.densify_start, r.iterations);
  o.multiscale = r.multiscale;
  o.appearance_warmup = 0;
  return o;
}

splat::Radiometry ReferenceRadiometry(const optim::SceneModel& model,
                                      const std::vector<optim::TrainingView>& views,
                                      const std::string& reference) {
  SATSPLAT_CHECK(!model.radiometry.empty(), "the model has no per-image radiometry");
  if (reference != kMeanColourReference) {
    for (std::size_t i = 0; i < views.size() && i < model.radiometry.size(); ++i) {
      if (views[i].name == reference) return model.radiometry[i];
    }
    Fail("refine.colour_reference: no image named '{}' (\"mean\" or one of the job's images)", reference);
  }
  splat::Radiometry m;
  m.gain.setZero();
  m.bias.setZero();
  m.ambient.setZero();
  for (const auto& r : model.radiometry) {
    m.gain += r.gain;
    m.bias += r.bias;
    m.ambient += r.ambient;
  }
  const double n = double(model.radiometry.size());
  m.gain /= n;
  m.bias /= n;
  m.ambient /= n;
  return m;
}

splat::Surfels<float> ModifiedSurfels(const splat::Surfels<float>& surfels, const splat::Radiometry& ref) {
  splat::Surfels<float> s = surfels;
  for (int i = 0; i < s.size(); ++i) {
    const Eigen::Vector3d a(s.features(i, 0), s.features(i, 1), s.features(i, 2));
    const Eigen::Vector3d c = (ref.gain * a + ref.bias).cwiseMax(0.0).cwiseMin(1.0);
    for (int ch = 0; ch < splat::kAlbedoChannels; ++ch) s.features(i, ch) = float(c[ch]);
  }
  return s;
}

io::Image RenderPseudoInput(const splat::Surfels<float>& surfels, const splat::Radiometry& reference,
                            const PseudoViewSpec& view, const optim::OptimiseOptions& options) {
  const splat::Surfels<float> modified = ModifiedSurfels(surfels, reference);
  splat::Radiometry identity;  // C = I, c = 0 (paper, "Novel View Sampling")
  identity.ambient = reference.ambient;
  const splat::AffineCamera& cam = view.camera;
  const splat::AffineCamera sun =
      geo::MakeSunCamera(cam, view.sun_dir_in_tile, {options.sun_margin_factor}).camera;
  const auto sv =
      splat::RenderSatelliteView<float>(modified, cam, sun, identity, optim::ImageFormationOptionsOf(options));
  io::Image out(cam.width, cam.height, worker::kRgbAlphaBands);
  for (int r = 0; r < cam.height; ++r)
    for (int c = 0; c < cam.width; ++c) {
      for (int ch = 0; ch < 3; ++ch) {
        const float v = sv.rendered.at(ch, r, c);
        out.at(ch, r, c) = std::isfinite(v) ? std::clamp(v, 0.0f, 1.0f) : 0.0f;
      }
      out.at(3, r, c) = std::clamp(sv.alpha.at(0, r, c), 0.0f, 1.0f);
    }
  return out;
}

optim::FixedRadiometryView PseudoTrainingView(const PseudoViewSpec& view, const io::Image& input,
                                              const io::Image& refined, const splat::Radiometry& reference) {
  const int w = view.camera.width, h = view.camera.height;
  SATSPLAT_CHECK(input.width == w && input.height == h && input.bands == worker::kRgbAlphaBands,
                 "pseudo view {}: the input is {}x{}x{}, expected {}x{}x{}", view.index, input.width, input.height,
                 input.bands, w, h, worker::kRgbAlphaBands);
  SATSPLAT_CHECK(refined.width == w && refined.height == h && refined.bands >= 3,
                 "pseudo view {}: the refined image is {}x{}x{}, expected {}x{}x3", view.index, refined.width,
                 refined.height, refined.bands, w, h);
  optim::FixedRadiometryView out;
  optim::TrainingView& v = out.view;
  v.name = "pseudo_c" + std::to_string(view.cycle) + "_v" + std::to_string(view.index);
  v.camera = view.camera;
  v.sun_dir_in_tile = view.sun_dir_in_tile;
  v.target = splat::Image<float>(3, h, w);
  v.mask = splat::Image<float>(1, h, w);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      for (int ch = 0; ch < 3; ++ch) v.target.at(ch, r, c) = refined.at(ch, r, c);
      v.mask.at(0, r, c) = input.at(3, r, c) >= worker::kHoleAlpha ? 1.0f : 0.0f;
    }
  out.radiometry = reference;
  return out;
}

std::uint64_t WorkerSeed(std::uint64_t seed, int cycle, int view) {
  // The protocol's seed is a JSON integer: keep it below 2^53 so that every JSON reader holds it exactly.
  return ViewSeed(seed, cycle, view) >> 11;
}

}  // namespace satsplat::refine
