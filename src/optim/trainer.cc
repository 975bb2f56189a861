#include "optim/trainer.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <type_traits>

#include "geo/affine.h"
#include "geo/sun.h"
#include "optim/densify.h"
#include "optim/geometry_terms.h"
#include "optim/multiscale.h"
#include "optim/resident_step.h"
#include "splat/backend.h"
#include "splat/image_formation.h"
#include "util/error.h"
#include "util/ordered_sum.h"
#include "util/quantile.h"
#include "util/timer.h"

namespace satsplat::optim {
namespace {

using Surf = splat::Surfels<float>;

template <typename T>
void Scale(splat::Image<T>* img, double s) {
  for (auto& v : img->data) v = T(v * s);
}

// The image without shadows: the rendered albedo (its first three channels) under the view's colour
// correction, R = C a + c.
Image<float> CorrectedAlbedo(const Image<float>& albedo, const splat::Radiometry& rad) {
  Image<float> r(3, albedo.height, albedo.width);
  const std::size_t plane = r.plane();
  for (std::size_t p = 0; p < plane; ++p) {
    const Eigen::Vector3d a(albedo.data[p], albedo.data[plane + p], albedo.data[2 * plane + p]);
    const Eigen::Vector3d v = rad.gain * a + rad.bias;
    for (int c = 0; c < 3; ++c) r.data[std::size_t(c) * plane + p] = float(v[c]);
  }
  return r;
}

// The gradient of CorrectedAlbedo for dL/dR = `grad`: written into the first three channels of *grad_albedo
// (allocated by the caller, like `albedo`), added into *grad_gain and *grad_bias.
void CorrectedAlbedoBackward(const Image<float>& albedo, const splat::Radiometry& rad, const Image<float>& grad,
                             Image<float>* grad_albedo, Eigen::Matrix3d* grad_gain, Eigen::Vector3d* grad_bias) {
  const std::size_t plane = albedo.plane();
  for (std::size_t p = 0; p < plane; ++p) {
    const Eigen::Vector3d d(grad.data[p], grad.data[plane + p], grad.data[2 * plane + p]);
    const Eigen::Vector3d a(albedo.data[p], albedo.data[plane + p], albedo.data[2 * plane + p]);
    const Eigen::Vector3d da = rad.gain.transpose() * d;
    for (int c = 0; c < 3; ++c) grad_albedo->data[std::size_t(c) * plane + p] = float(da[c]);
    *grad_gain += d * a.transpose();
    *grad_bias += d;
  }
}

// Values of an image pair from which Psnr runs on the threads.
constexpr std::size_t kPsnrParallelValues = 4096;

// Seconds since the last lap, and a new lap.
double Lap(Timer* t) {
  const double s = t->Seconds();
  t->Restart();
  return s;
}

// The kinds of the optimiser's per-image groups, named "<kind>/<image index>" in checkpoints.
constexpr const char* kGainGroup = "gain";
constexpr const char* kBiasGroup = "bias";
constexpr const char* kAmbientGroup = "ambient";
constexpr const char* kOffsetGroup = "offset";

}  // namespace

StepTimes& StepTimes::operator+=(const StepTimes& o) {
  render += o.render;
  losses += o.losses;
  backward += o.backward;
  geometry += o.geometry;
  refine += o.refine;
  update += o.update;
  densify += o.densify;
  return *this;
}

splat::ImageFormationOptions ImageFormationOptionsOf(const OptimiseOptions& options) {
  splat::ImageFormationOptions fo;
  fo.shadow_density = options.shadow_density;
  fo.shadow_bias_m = options.shadow_bias_m;
  fo.normalise_altitude = options.normalise_altitude;
  fo.median_receiver = options.median_receiver;
  fo.receiver_gradient = options.shadow_receiver_gradient;
  fo.caster_gradient = options.shadow_caster_gradient;
  fo.backend = options.backend;
  return fo;
}

struct Trainer::Grads {
  Surf surfels;
  Eigen::Matrix3d gain = Eigen::Matrix3d::Zero();
  Eigen::Vector3d bias = Eigen::Vector3d::Zero(), ambient = Eigen::Vector3d::Zero();
  Eigen::Vector2d offset = Eigen::Vector2d::Zero();
  Grads(int n, int c) : surfels(n, c) { surfels.SetZero(); }
};

double DepthUnitM(const splat::RowsOf<float, 3>& means_in_tile) {
  if (means_in_tile.rows() == 0) return kMinDepthUnitM;
  std::vector<float> z(means_in_tile.rows());
  for (Eigen::Index i = 0; i < means_in_tile.rows(); ++i) z[std::size_t(i)] = means_in_tile(i, 2);
  const double lo = QuantileInPlace(z, kDepthUnitPercentile), hi = QuantileInPlace(z, 1.0 - kDepthUnitPercentile);
  return std::max(kMinDepthUnitM, 0.5 * (hi - lo));
}

double Psnr(const splat::Image<float>& a, const splat::Image<float>& b, const splat::Image<float>* mask) {
  const std::size_t plane = a.plane(), w = std::size_t(a.width);
  double count = double(a.data.size());
  if (mask) {
    double valid = 0;
    for (const float m : mask->data) valid += m > 0 ? double(m) : 0.0;
    count = valid * a.channels;
  }
  // The squared errors per row of each channel on the threads (rows summed in order).
  const double se = OrderedSum(std::ptrdiff_t(a.channels) * a.height, a.data.size() >= kPsnrParallelValues,
                               [&](std::ptrdiff_t block) {
                                 const std::size_t i0 = std::size_t(block) * w;
                                 double part = 0;
                                 for (std::size_t i = i0; i < i0 + w; ++i) {
                                   const double m = mask ? mask->data[i % plane] : 1.0;
                                   if (m <= 0) continue;
                                   const double d = double(std::clamp(a.data[i], 0.0f, 1.0f)) - b.data[i];
                                   part += m * d * d;
                                 }
                                 return part;
                               });
  const double mse = se / std::max(1.0, count);
  return mse > 0 ? -10.0 * std::log10(mse) : 99.0;
}

Trainer::Trainer(std::vector<TrainingView> views, SceneModel model, const OptimiseOptions& options,
                 double scene_half_extent_m, double source_gsd_m)
    : Trainer(std::move(views), std::move(model), options, scene_half_extent_m, source_gsd_m,
              DefaultDensifyStrategy(options)) {}

Trainer::Trainer(std::vector<TrainingView> views, SceneModel model, const OptimiseOptions& options,
                 double scene_half_extent_m, double /*source_gsd_m*/, std::unique_ptr<DensifyStrategy> densify)
    : views_(std::move(views)),
      model_(std::move(model)),
      opt_(options),
      half_extent_(scene_half_extent_m),
      rng_(options.seed),
      densify_(std::move(densify)) {
  opt_.Check();
  SATSPLAT_CHECK(!views_.empty(), "the optimisation needs at least one view");
  SATSPLAT_CHECK(model_.surfels.size() > 0, "the optimisation needs surfels to start from");
  SATSPLAT_CHECK(model_.surfels.channels() >= 3, "surfels need 3 albedo channels");
  model_.radiometry.resize(views_.size());
  model_.camera_offsets_px.resize(views_.size(), Eigen::Vector2d::Zero());
  for (const auto& v : views_) {
    SATSPLAT_CHECK(
        v.target.channels == 3 && v.target.width == v.camera.width && v.target.height == v.camera.height,
        "view {}: target must be 3 x {} x {}", v.name, v.camera.height, v.camera.width);
  }
  means_.learning_rate = opt_.lr.means;
  quats_.learning_rate = opt_.lr.rotations;
  scales_.learning_rate = opt_.lr.scales;
  opacities_.learning_rate = opt_.lr.opacities;
  features_.learning_rate = opt_.lr.colors;
  const std::size_t n = views_.size();
  gains_.assign(n, AdamGroup{opt_.lr.color_correction, {}, {}, 0});
  biases_.assign(n, AdamGroup{opt_.lr.color_correction, {}, {}, 0});
  ambients_.assign(n, AdamGroup{opt_.lr.ambient, {}, {}, 0});
  offsets_.assign(n, AdamGroup{opt_.lr.camera_offsets, {}, {}, 0});
  initial_surfels_ = model_.surfels.size();
  depth_unit_m_ = DepthUnitM(model_.surfels.means_in_tile);
  for (const auto& v : views_) {
    double w = 0;
    if (v.mask.empty()) {
      w = double(v.camera.width) * v.camera.height;
    } else {
      for (float m : v.mask.data) w += std::max(0.0f, m);
    }
    loss_pixels_.push_back(std::max(1.0, w));
  }
  CheckDeviceMemory();
}

std::string DeviceMemoryPlan::Describe() const {
  std::string s = fmt::format("{:.2f} GiB ({} surfels at most, view {} x {}", double(bytes) / double(1ull << 30),
                              surfels, view_width, view_height);
  if (sun_width > 0) s += fmt::format(", sun view {} x {}", sun_width, sun_height);
  if (resident_bytes > 0)
    s += fmt::format(", {:.2f} GiB of it the resident step's", double(resident_bytes) / double(1ull << 30));
  return s + ")";
}

DeviceMemoryPlan Trainer::PlanDeviceMemory() const {
  DeviceMemoryPlan plan;
  const int n = model_.surfels.size(), channels = model_.surfels.channels();
  plan.surfels =
      densify_ != nullptr ? std::max(n, int(std::ceil(opt_.densification.max_growth * initial_surfels_))) : n;
  const auto render = [&](int w, int h, int c) {
    return splat::PlanRenderMemory(plan.surfels, c, w, h, splat::kPlannedEntriesPerSurfel, true);
  };
  const auto consider = [&](const TrainingView& v) {
    const splat::AffineCamera& cam = v.camera;
    std::size_t bytes = 0;
    int sw = 0, sh = 0;
    if (opt_.shadows) {
      const splat::AffineCamera sun = SunCameraFor(cam, v.sun_dir_in_tile);
      sw = sun.width;
      sh = sun.height;
      const splat::RenderMemoryPlan m = render(cam.width, cam.height, channels), s = render(sw, sh, 0);
      bytes = m.forward_bytes + s.forward_bytes + std::max(m.backward_bytes, s.backward_bytes);
    } else {
      bytes = render(cam.width, cam.height, channels).Peak();
    }
    if (bytes > plan.bytes) {
      plan.bytes = bytes;
      plan.view_width = cam.width;
      plan.view_height = cam.height;
      plan.sun_width = sw;
      plan.sun_height = sh;
    }
  };
  for (const auto& v : views_) consider(v);
  for (const auto& e : extra_) consider(e.view);
  std::size_t refine_forward = 0;
  if (opt_.multiscale) {
    const int px = opt_.refine.image_size;
    const splat::RenderMemoryPlan r = render(px, px, 0);
    refine_forward = r.forward_bytes;
    if (r.Peak() > plan.bytes) {
      plan = DeviceMemoryPlan{r.Peak(), plan.surfels, px, px, 0, 0, 0};
    }
  }
  // The resident step's own buffers (optim/resident_step.h) beside the renders: the surfels' arrays, the views'
  // images and the refinement render's state, which it keeps while the training view's are alive.
  std::size_t pixels = 0;
  for (const auto& v : views_)
    pixels = std::max(pixels, std::size_t(v.camera.width) * std::size_t(v.camera.height));
  for (const auto& e : extra_) {
    pixels = std::max(pixels, std::size_t(e.view.camera.width) * std::size_t(e.view.camera.height));
  }
  plan.resident_bytes = ResidentSurfelBytes(plan.surfels, channels) +
                        pixels * std::size_t(kResidentFloatsPerPixel + channels) * sizeof(float) + refine_forward;
  plan.bytes += plan.resident_bytes;
  return plan;
}

void Trainer::CheckDeviceMemory() const {
  if (opt_.backend == nullptr || !opt_.backend->on_device()) return;
  const DeviceMemoryPlan plan = PlanDeviceMemory();
  const std::size_t free_bytes = opt_.backend->MemoryAvailableBytes();
  const double gib = double(1ull << 30);
  const double limit_gib =
      opt_.gpu_memory_gb > 0 ? std::min(opt_.gpu_memory_gb, double(free_bytes) / gib) : double(free_bytes) / gib;
  SATSPLAT_CHECK(
      double(plan.bytes) <= limit_gib * gib,
      "the tile needs about {} of device memory on {} and {:.2f} GiB may be used (compute.gpu_memory_gb "
      "= {}, {:.2f} GiB free on the device): use a smaller tile or a larger device",
      plan.Describe(), opt_.backend->name(), limit_gib, opt_.gpu_memory_gb, double(free_bytes) / gib);
}

Trainer::Trainer(Trainer&&) noexcept = default;
Trainer& Trainer::operator=(Trainer&&) noexcept = default;
Trainer::~Trainer() = default;

int Trainer::NextView() {
  if (order_pos_ >= int(order_.size())) {
    order_.resize(views_.size());
    std::iota(order_.begin(), order_.end(), 0);
    std::shuffle(order_.begin(), order_.end(), rng_.engine());
    if (!extra_.empty()) {
      // round(w N) originals: whole passes over the shuffled originals, then a prefix of them.
      const int n = int(views_.size());
      const int picks = int(std::lround(original_weight_ * n));
      std::vector<int> epoch;
      for (int k = 0; k < picks; ++k) epoch.push_back(order_[std::size_t(k % n)]);
      for (int k = 0; k < int(extra_.size()); ++k) epoch.push_back(n + k);
      std::shuffle(epoch.begin(), epoch.end(), rng_.engine());
      order_ = std::move(epoch);
    }
    order_pos_ = 0;
  }
  return order_[std::size_t(order_pos_++)];
}

void Trainer::SetExtraViews(std::vector<FixedRadiometryView> extra, double original_weight) {
  SATSPLAT_CHECK(std::isfinite(original_weight) && original_weight >= 0, "original_weight must be >= 0, got {}",
                 original_weight);
  SATSPLAT_CHECK(!extra.empty() || original_weight > 0, "an epoch needs views");
  loss_pixels_.resize(views_.size());
  for (const auto& e : extra) {
    const TrainingView& v = e.view;
    SATSPLAT_CHECK(
        v.target.channels == 3 && v.target.width == v.camera.width && v.target.height == v.camera.height,
        "extra view {}: target must be 3 x {} x {}", v.name, v.camera.height, v.camera.width);
    double w = 0;
    if (v.mask.empty()) {
      w = double(v.camera.width) * v.camera.height;
    } else {
      for (float m : v.mask.data) w += std::max(0.0f, m);
    }
    loss_pixels_.push_back(std::max(1.0, w));
  }
  extra_ = std::move(extra);
  original_weight_ = original_weight;
  order_.clear();
  order_pos_ = 0;
  if (resident_ != nullptr) resident_->ForgetViews();
  CheckDeviceMemory();
}

splat::AffineCamera Trainer::CameraOf(int i) const {
  splat::AffineCamera c = views_[std::size_t(i)].camera;
  c.b += model_.camera_offsets_px[std::size_t(i)];
  return c;
}

splat::AffineCamera Trainer::SunCameraFor(const splat::AffineCamera& cam, const Eigen::Vector3d& sun_dir) const {
  return geo::MakeSunCamera(cam, sun_dir, {opt_.sun_margin_factor}).camera;
}

splat::AffineCamera Trainer::SunCameraOf(int i) const {
  return SunCameraFor(CameraOf(i), views_[std::size_t(i)].sun_dir_in_tile);
}

splat::Image<float> Trainer::RenderView(int i) const {
  SyncFromResident();
  const splat::AffineCamera cam = CameraOf(i);
  const splat::Radiometry& rad = model_.radiometry[std::size_t(i)];
  if (opt_.shadows) {
    return splat::RenderSatelliteView<float>(model_.surfels, cam, SunCameraOf(i), rad,
                                             ImageFormationOptionsOf(opt_))
        .rendered;
  }
  splat::RenderOptions ro;
  ro.backend = opt_.backend;
  return CorrectedAlbedo(splat::Render<float>(model_.surfels, cam, ro).features, rad);
}

Trainer::StepView Trainer::BeginStep(StepStats* st) {
  st->iteration = iteration_;
  StepView v;
  v.index = NextView();
  st->view = v.index;
  // An extra view (index past the originals) has its own camera and its radiometry held fixed.
  const int n_original = int(views_.size());
  v.extra = v.index >= n_original;
  if (v.extra) {
    const FixedRadiometryView& e = extra_[std::size_t(v.index - n_original)];
    v.view = &e.view;
    v.camera = e.view.camera;
    v.fixed_radiometry = e.radiometry;
  } else {
    v.view = &views_[std::size_t(v.index)];
    v.camera = CameraOf(v.index);
    v.model_radiometry = &model_.radiometry[std::size_t(v.index)];
  }
  return v;
}

void Trainer::UpdateImageGroups(StepView& v, const Eigen::Matrix3d& gain, const Eigen::Vector3d& bias,
                                const Eigen::Vector3d& ambient, const Eigen::Vector2d& offset) {
  if (v.extra) return;
  const std::size_t i = std::size_t(v.index);
  splat::Radiometry& rad = v.radiometry();
  gains_[i].Update(rad.gain.data(), gain.data(), 9, adam_);
  biases_[i].Update(rad.bias.data(), bias.data(), 3, adam_);
  ambients_[i].Update(rad.ambient.data(), ambient.data(), 3, adam_);
  rad.ambient = rad.ambient.cwiseMax(0.0).cwiseMin(1.0);
  if (opt_.camera_offsets) offsets_[i].Update(model_.camera_offsets_px[i].data(), offset.data(), 2, adam_);
}

double Trainer::MeansLearningRate() const {
  const double progress = opt_.iterations > 0 ? std::min(1.0, double(iteration_) / opt_.iterations) : 0.0;
  return opt_.lr.means * std::pow(opt_.lr.means_final_ratio, progress);
}

double Trainer::TotalLoss(const StepStats& st, bool depth_on) const {
  const LossWeights& w = opt_.weights;
  return w.img * st.loss_img + w.shadow * st.loss_shadow + w.norm * st.loss_norm + w.dist * st.loss_dist +
         w.ent * st.loss_ent + (depth_on ? w.depth * st.loss_depth : 0.0);
}

void Trainer::ApplySurfelStep(const Grads& g, bool geometry_only) {
  Surf& s = model_.surfels;
  if (iteration_ < opt_.appearance_warmup) {
    if (!geometry_only) {
      features_.Update(s.features.data(), g.surfels.features.data(), std::size_t(s.size()) * s.channels(), adam_);
      s.features = s.features.cwiseMax(0.0f).cwiseMin(1.0f);
    }
    return;
  }
  means_.learning_rate = MeansLearningRate();
  const std::size_t n = std::size_t(s.size());
  means_.Update(s.means_in_tile.data(), g.surfels.means_in_tile.data(), n * 3, adam_);
  quats_.Update(s.quats.data(), g.surfels.quats.data(), n * 4, adam_);
  scales_.Update(s.log_scales.data(), g.surfels.log_scales.data(), n * 2, adam_);
  opacities_.Update(s.opacity_logits.data(), g.surfels.opacity_logits.data(), n, adam_);
  if (!geometry_only) {
    features_.Update(s.features.data(), g.surfels.features.data(), n * std::size_t(s.channels()), adam_);
    s.features = s.features.cwiseMax(0.0f).cwiseMin(1.0f);  // albedo stays physical
  }
}

StepStats Trainer::Step() {
  if (resident_ != nullptr) return ResidentStepOnce();
  StepStats st;
  StepTimes& time = st.seconds;
  Timer lap;
  StepView step_view = BeginStep(&st);
  const int vi = step_view.index;
  const TrainingView& view = *step_view.view;
  const splat::AffineCamera cam = step_view.camera;
  splat::Radiometry& rad = step_view.radiometry();
  const LossWeights& w = opt_.weights;
  const Image<float>* mask = view.mask.empty() ? nullptr : &view.mask;
  Grads g(model_.surfels.size(), model_.surfels.channels());
  splat::DensifyStats* view_stats = densify_ ? densify_->BeforeBackward(model_.surfels.size()) : nullptr;
  time.update += Lap(&lap);  // the gradient buffers' allocation

  // The geometric regularisers on the training view (and the depth prior early on) read the same main render as
  // the image term: one forward and one backward for both (GeometryTermsOnOutputs, optim/geometry_terms.h).
  const bool depth_on = opt_.depth_prior && iteration_ < opt_.depth_prior_iterations;
  const GeometryWeights geometry_weights{w.norm, w.dist, depth_on ? w.depth : 0.0};
  const bool geometry_on = AnyGeometryTerm(geometry_weights);
  GeometryLosses geometry;
  splat::OutputGrads<float> geometry_grads;

  // Image term through the shadowed image formation (or plain albedo under C, c without shadows).
  if (opt_.shadows) {
    splat::ImageFormationOptions fo = ImageFormationOptionsOf(opt_);
    fo.geometry_outputs = geometry_on;
    const splat::AffineCamera sun = SunCameraFor(cam, view.sun_dir_in_tile);
    const auto sv = splat::RenderSatelliteView<float>(model_.surfels, cam, sun, rad, fo);
    time.render += Lap(&lap);
    Image<float> dR, dV;
    st.loss_img = ImageLoss<float>(sv.rendered, view.target, mask, w.ssim, &dR);
    Scale(&dR, w.img);
    if (w.shadow > 0) {
      st.loss_shadow = ShadowEntropyLoss<float>(sv.visibility, mask, &dV);
      Scale(&dV, w.shadow);
    }
    st.psnr = Psnr(sv.rendered, view.target, mask);
    time.losses += Lap(&lap);
    if (geometry_on) {
      GeometryTermsOnOutputs<float>(sv.main_geometry, cam, opt_, depth_unit_m_, geometry_weights,
                                    depth_on ? &view.mono_depth : nullptr, mask, &geometry_grads, &geometry);
      time.geometry += Lap(&lap);
    }
    splat::SatelliteViewGrads<float> vg;
    vg.surfels = std::move(g.surfels);  // both renders' gradients are added into the step's
    splat::RenderSatelliteViewBackwardAdd<float>(model_.surfels, cam, sun, rad, fo, sv, dR, dV, &vg, view_stats,
                                                 geometry_on ? &geometry_grads : nullptr);
    g.surfels = std::move(vg.surfels);
    g.gain += vg.gain;
    g.bias += vg.bias;
    g.ambient += vg.ambient;
    g.offset += vg.b_main + vg.b_sun;
    time.backward += Lap(&lap);
  } else {
    splat::RenderOptions ro = geometry_on ? GeometryRenderOptions() : splat::RenderOptions{};
    ro.features = true;
    ro.backend = opt_.backend;
    splat::RenderState<float> state;
    const auto out = splat::Render<float>(model_.surfels, cam, ro, &state);
    const Image<float> R = CorrectedAlbedo(out.features, rad);
    time.render += Lap(&lap);
    Image<float> dR;
    st.loss_img = ImageLoss<float>(R, view.target, mask, w.ssim, &dR);
    Scale(&dR, w.img);
    st.psnr = Psnr(R, view.target, mask);
    time.losses += Lap(&lap);
    splat::OutputGrads<float> og;
    if (geometry_on) {
      GeometryTermsOnOutputs<float>(out, cam, opt_, depth_unit_m_, geometry_weights,
                                    depth_on ? &view.mono_depth : nullptr, mask, &og, &geometry);
      time.geometry += Lap(&lap);
    }
    og.features = Image<float>(model_.surfels.channels(), cam.height, cam.width);
    CorrectedAlbedoBackward(out.features, rad, dR, &og.features, &g.gain, &g.bias);
    splat::RenderBackwardAdd<float>(model_.surfels, cam, ro, state, og, &g.surfels, &g.offset, view_stats);
    time.backward += Lap(&lap);
  }

  if (densify_) densify_->AfterBackward({vi, loss_pixels_[std::size_t(vi)]});
  time.densify += Lap(&lap);

  st.loss_norm += geometry.norm;
  st.loss_dist += geometry.dist;
  st.loss_depth += geometry.depth;
  // The opacity entropy on the surfels the view's terms reach (AddReachedOpacityEntropy, optim/geometry_terms.h).
  if (w.ent > 0) {
    st.loss_ent = AddReachedOpacityEntropy(w.ent, model_.surfels.opacity_logits, ReachedSurfels(g.surfels),
                                           &g.surfels.opacity_logits);
  }
  time.geometry += Lap(&lap);
  st.loss_total = TotalLoss(st, depth_on);

  // Multi-scale refinement folded into this step (MultiscaleOptions::own_step false): L_refine's gradient on a
  // random novel camera joins the main gradient, and Adam takes one step on the sum.
  const bool refine = RefinementEnabled(opt_);
  if (refine && !opt_.refine.own_step) {
    const double mean_z = model_.surfels.means_in_tile.col(2).cast<double>().mean();
    const splat::AffineCamera novel = SampleNovelCamera(opt_.refine, half_extent_, mean_z, &rng_);
    if (iteration_ >= opt_.appearance_warmup) {
      st.loss_refine = RefineLoss(model_.surfels, novel, opt_, depth_unit_m_, &g.surfels);
    }
    time.refine += Lap(&lap);
  }
  ApplySurfelStep(g, false);
  UpdateImageGroups(step_view, g.gain, g.bias, g.ambient, g.offset);
  time.update += Lap(&lap);

  // Multi-scale geometric refinement: one more step of L_refine on a random novel camera, with its own moments
  // (RefineOptimiser, optim/multiscale.h). The camera is drawn also during the appearance warm-up, so that the
  // random sequence does not depend on it.
  if (refine && opt_.refine.own_step) {
    const double mean_z = model_.surfels.means_in_tile.col(2).cast<double>().mean();
    const splat::AffineCamera novel = SampleNovelCamera(opt_.refine, half_extent_, mean_z, &rng_);
    if (iteration_ >= opt_.appearance_warmup) {
      st.loss_refine =
          RefineStep(novel, opt_, depth_unit_m_, means_.learning_rate, adam_, &refine_, &model_.surfels);
    }
    time.refine += Lap(&lap);
  }

  ++iteration_;
  if (densify_) {
    const Surf& s = model_.surfels;
    const DensifyTarget target{&model_.surfels,
                               {{&means_, int(s.means_in_tile.cols())},
                                {&quats_, int(s.quats.cols())},
                                {&scales_, int(s.log_scales.cols())},
                                {&opacities_, 1},
                                {&features_, s.channels()},
                                {&refine_.means, int(s.means_in_tile.cols())},
                                {&refine_.quats, int(s.quats.cols())},
                                {&refine_.scales, int(s.log_scales.cols())},
                                {&refine_.opacities, 1}},
                               initial_surfels_,
                               &rng_,
                               iteration_ >= opt_.iterations};
    densify_->StepEnd(iteration_, target);
  }
  time.densify += Lap(&lap);
  st.surfels = model_.surfels.size();
  return st;
}

template <typename Self>
auto Trainer::NamedGroups(Self& self) {
  using Group = std::conditional_t<std::is_const_v<Self>, const AdamGroup, AdamGroup>;
  std::vector<std::pair<std::string, Group*>> groups = {{"means", &self.means_},
                                                        {"quats", &self.quats_},
                                                        {"scales", &self.scales_},
                                                        {"opacities", &self.opacities_},
                                                        {"features", &self.features_},
                                                        {"refine/means", &self.refine_.means},
                                                        {"refine/quats", &self.refine_.quats},
                                                        {"refine/scales", &self.refine_.scales},
                                                        {"refine/opacities", &self.refine_.opacities}};
  for (std::size_t i = 0; i < self.views_.size(); ++i) {
    groups.emplace_back(fmt::format("{}/{}", kGainGroup, i), &self.gains_[i]);
    groups.emplace_back(fmt::format("{}/{}", kBiasGroup, i), &self.biases_[i]);
    groups.emplace_back(fmt::format("{}/{}", kAmbientGroup, i), &self.ambients_[i]);
    groups.emplace_back(fmt::format("{}/{}", kOffsetGroup, i), &self.offsets_[i]);
  }
  return groups;
}

TrainerState Trainer::SaveState() const {
  SyncFromResident();
  TrainerState t;
  t.iteration = iteration_;
  t.model = model_;
  for (const auto& [name, group] : NamedGroups(*this)) t.groups.emplace_back(name, *group);
  t.rng_state = rng_.State();
  t.order = order_;
  t.order_pos = order_pos_;
  t.initial_surfels = initial_surfels_;
  return t;
}

void Trainer::LoadState(const TrainerState& t) {
  SATSPLAT_CHECK(t.model.radiometry.size() == views_.size(), "checkpoint has {} images, the job has {}",
                 t.model.radiometry.size(), views_.size());
  iteration_ = t.iteration;
  model_ = t.model;
  const auto groups = NamedGroups(*this);
  for (const auto& [name, group] : t.groups) {
    const std::string& group_name = name;  // clang 14 cannot capture a structured binding (C++20)
    const auto it =
        std::find_if(groups.begin(), groups.end(), [&](const auto& g) { return g.first == group_name; });
    if (it == groups.end()) {
      const std::string kind = name.substr(0, name.find('/'));
      const bool per_image = kind != name && (kind == kGainGroup || kind == kBiasGroup || kind == kAmbientGroup ||
                                              kind == kOffsetGroup);
      SATSPLAT_CHECK(!per_image, "optimiser group '{}' names a missing image", name);
      Fail("unknown optimiser group '{}' in checkpoint", name);
    }
    *it->second = group;
  }
  rng_.SetState(t.rng_state);
  order_ = t.order;
  order_pos_ = t.order_pos;
  for (int k : order_) {
    SATSPLAT_CHECK(k >= 0 && k < int(views_.size() + extra_.size()),
                   "checkpoint's epoch names view {}; the trainer has {} (set its extra views before LoadState)",
                   k, views_.size() + extra_.size());
  }
  initial_surfels_ = t.initial_surfels;
  if (densify_) densify_->Reset(model_.surfels.size());
  if (resident_ != nullptr) {
    const std::array<AdamGroup*, kResidentGroups> g = SurfelGroups();
    std::array<const AdamGroup*, kResidentGroups> cg{};
    for (std::size_t k = 0; k < g.size(); ++k) cg[k] = g[k];
    resident_->Load(model_.surfels, cg);
  }
}

std::array<AdamGroup*, kResidentGroups> Trainer::SurfelGroups() {
  return {&means_,        &quats_,        &scales_,        &opacities_,       &features_,
          &refine_.means, &refine_.quats, &refine_.scales, &refine_.opacities};
}

void Trainer::SyncFromResident() const {
  if (resident_ == nullptr) return;
  // The host copies of the resident state are caches of it: filling them does not change the trainer.
  Trainer& self = const_cast<Trainer&>(*this);
  resident_->Store(&self.model_.surfels, self.SurfelGroups());
}

const SceneModel& Trainer::model() const {
  SyncFromResident();
  return model_;
}

void Trainer::SetResidentStep(std::unique_ptr<ResidentStep> step) {
  if (step != nullptr) {
    SATSPLAT_CHECK(densify_ == nullptr || dynamic_cast<GradientDensify*>(densify_.get()) != nullptr,
                   "a resident step ({}) densifies as GradientDensify; this trainer has another strategy",
                   step->name());
  }
  SyncFromResident();
  resident_ = std::move(step);
  if (resident_ == nullptr) {
    if (densify_) densify_->Reset(model_.surfels.size());
    return;
  }
  const std::array<AdamGroup*, kResidentGroups> g = SurfelGroups();
  std::array<const AdamGroup*, kResidentGroups> cg{};
  for (std::size_t k = 0; k < g.size(); ++k) cg[k] = g[k];
  resident_->Load(model_.surfels, cg);
}

namespace {

// AdamGroup::Update's bookkeeping for a group whose moments are resident: the next step's count and constants.
AdamStepConstants NextStep(AdamGroup* g, const AdamOptions& o) {
  ++g->step;
  const double c1 = 1.0 - std::pow(o.beta1, double(g->step)), c2 = 1.0 - std::pow(o.beta2, double(g->step));
  return AdamConstantsOf(g->learning_rate, c1, c2, o);
}

}  // namespace

// Trainer::Step with the surfels resident in resident_: the same sequence, the per-image and per-step decisions
// here, the rest there.
StepStats Trainer::ResidentStepOnce() {
  StepStats st;
  StepTimes& time = st.seconds;
  Timer lap;
  StepView step_view = BeginStep(&st);
  const LossWeights& w = opt_.weights;
  const bool depth_on = opt_.depth_prior && iteration_ < opt_.depth_prior_iterations;
  ResidentViewPlan plan;
  plan.view = step_view.index;
  plan.data = step_view.view;
  plan.camera = step_view.camera;
  plan.sun = opt_.shadows ? SunCameraFor(plan.camera, plan.data->sun_dir_in_tile) : plan.camera;
  plan.radiometry = step_view.radiometry();
  plan.geometry = AnyGeometryTerm({w.norm, w.dist, depth_on ? w.depth : 0.0});
  plan.depth = depth_on;
  plan.loss_pixels = loss_pixels_[std::size_t(step_view.index)];
  plan.densify_stats = densify_ != nullptr;
  const ResidentViewResult r = resident_->TrainView(plan);
  time.render += Lap(&lap);  // the view's forward, losses and backward in one phase: they run on resident_
  st.loss_img = r.loss_img;
  st.loss_shadow = r.loss_shadow;
  st.psnr = r.psnr;
  st.loss_norm = r.loss_norm;
  st.loss_dist = r.loss_dist;
  st.loss_depth = r.loss_depth;
  st.loss_ent = r.loss_ent;
  st.loss_total = TotalLoss(st, depth_on);

  const bool refine = RefinementEnabled(opt_);
  if (refine && !opt_.refine.own_step) {
    const splat::AffineCamera novel =
        SampleNovelCamera(opt_.refine, half_extent_, resident_->MeanAltitude(), &rng_);
    if (iteration_ >= opt_.appearance_warmup) st.loss_refine = resident_->AddRefineLoss(novel);
    time.refine += Lap(&lap);
  }
  // ApplySurfelStep's groups and schedule.
  std::array<AdamStepConstants, 5> k{};
  std::array<const AdamStepConstants*, 5> kp{};
  AdamGroup* groups[5] = {&means_, &quats_, &scales_, &opacities_, &features_};
  const bool warmup = iteration_ < opt_.appearance_warmup;
  if (!warmup) means_.learning_rate = MeansLearningRate();
  for (int gi = warmup ? 4 : 0; gi < 5; ++gi) {
    k[std::size_t(gi)] = NextStep(groups[gi], adam_);
    kp[std::size_t(gi)] = &k[std::size_t(gi)];
  }
  resident_->ApplySurfelStep(kp);
  UpdateImageGroups(step_view, r.gain, r.bias, r.ambient, r.offset);
  time.update += Lap(&lap);

  if (refine && opt_.refine.own_step) {
    const splat::AffineCamera novel =
        SampleNovelCamera(opt_.refine, half_extent_, resident_->MeanAltitude(), &rng_);
    if (iteration_ >= opt_.appearance_warmup) {
      refine_.means.learning_rate = means_.learning_rate;
      refine_.quats.learning_rate = opt_.lr.rotations;
      refine_.scales.learning_rate = opt_.lr.scales;
      refine_.opacities.learning_rate = opt_.lr.opacities;
      const std::array<AdamStepConstants, 4> rk = {
          NextStep(&refine_.means, adam_), NextStep(&refine_.quats, adam_), NextStep(&refine_.scales, adam_),
          NextStep(&refine_.opacities, adam_)};
      st.loss_refine = resident_->RefineStep(novel, rk);
    }
    time.refine += Lap(&lap);
  }

  ++iteration_;
  if (densify_) resident_->DensifyStepEnd(iteration_, iteration_ >= opt_.iterations, initial_surfels_, &rng_);
  time.densify += Lap(&lap);
  st.surfels = resident_->size();
  return st;
}

}  // namespace satsplat::optim
