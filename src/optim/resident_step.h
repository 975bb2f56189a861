#pragma once
// The training step with the surfels, their gradient and their Adam moments resident in an executor's memory
// (docs/architecture.md, "Compute backends"): what Trainer::Step does on the CPU, as the same sequence of renders,
// losses, backward passes, optimiser steps and densification on buffers that stay where the executor keeps them,
// with only scalars crossing to the host (the losses, the view's radiometric sums, the plan counts of a
// densification, the mean altitude). The trainer keeps what is per image and per step on the host (the view
// order, the cameras, C, c, L_a and the camera offsets and their Adam, the learning-rate schedule, the Adam step
// counts, the random draws) and calls a ResidentStep for the rest (Trainer::SetResidentStep).
//
// ResidentStepOn<E> is the implementation over an executor E: image_formation_kernels.h's interface (Launch, Sum,
// Buffer, FiniteRange, Render, RenderBackwardAdd, Shade, ShadeBackward) plus the losses' and densification's
// sequences as named calls (ImageLoss, PerPixelMean, OpacityEntropy, PearsonDepth, NormalConsistency,
// DensifyPlan: losses_cuda_kernels.h's and densify_kernels.h's signatures less the workspace) and Copy(dst, src,
// bytes) between the host and E's memory. The CUDA executor is optim_cuda's (resident_step_cuda.h); the host one
// is the tests' (tests/optim/host_step_executor.h), which checks this sequence against Trainer::Step.

#include <Eigen/Core>
#include <Eigen/LU>
#include <array>
#include <cmath>
#include <cstddef>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "optim/adam.h"
#include "optim/densify.h"
#include "optim/densify_kernels.h"
#include "optim/geometry_terms.h"
#include "optim/loss_kernels.h"
#include "optim/losses.h"
#include "optim/multiscale.h"
#include "optim/step_math.h"
#include "optim/trainer.h"
#include "splat/image_formation_kernels.h"
#include "util/rng.h"

namespace satsplat::optim {

// The moment groups that follow the surfels, in the trainer's checkpoint order: means, quats, scales,
// opacities, features, refine/means, refine/quats, refine/scales, refine/opacities.
inline constexpr int kResidentGroups = 9;

// Device bytes a ResidentStepOn holds for `surfels` surfels of `channels` feature channels, besides its renders'
// (splat::PlanRenderMemory) and its views' images: the surfels twice (a densification writes the next array
// beside the current one), the step's and L_refine's gradients, the nine groups' m and v in double twice, the
// statistics (interval and view), densification's plan (choice, flags, positions, sources), the reached flags,
// the entropy's gradient and a double per surfel of sums; and the CUDA executor's backward scratch (a gradient,
// dL/dx0 and the entry count per surfel).
inline std::size_t ResidentSurfelBytes(long long surfels, int channels) {
  const std::size_t n = std::size_t(surfels), params = std::size_t(10 + channels);
  const std::size_t moment_values = params + 10;  // the five main groups' values, then the four refine groups'
  return n * (2 * params * sizeof(float)          // surfels, current and next
              + 2 * params * sizeof(float)        // the step's and L_refine's gradients
              + 2 * 2 * moment_values * sizeof(double)  // m and v, current and next
              + 2 * (sizeof(double) + sizeof(int))      // statistics: the interval's and the view's
              + 1 + 3 * sizeof(int) + 3 * sizeof(long long) + 2 * sizeof(int) + 1  // plan, reached
              + sizeof(float) + sizeof(double)                                     // entropy gradient, sums
              + (params + 2) * sizeof(float) + sizeof(int));  // the executor's backward scratch
}

// What the trainer decides for the training view's part of one step.
struct ResidentViewPlan {
  int view = 0;                        // index in the trainer's epoch (originals, then extra views)
  const TrainingView* data = nullptr;  // its target, mask and mono depth (uploaded once per index)
  splat::AffineCamera camera, sun;     // the view's camera (with its offset) and its sun camera
  splat::Radiometry radiometry;
  bool geometry = false;   // the normal, distortion and (depth_prior) depth terms on the main render
  bool depth = false;      // the depth prior this step
  double loss_pixels = 1;  // BackwardInfo::loss_pixels (densification's statistics)
  bool densify_stats = false;
};

// What the training view's part returns: StepStats' losses and the view's radiometric and camera gradients.
struct ResidentViewResult {
  double loss_img = 0, loss_shadow = 0, loss_norm = 0, loss_dist = 0, loss_depth = 0, loss_ent = 0, psnr = 0;
  Eigen::Matrix3d gain = Eigen::Matrix3d::Zero();
  Eigen::Vector3d bias = Eigen::Vector3d::Zero(), ambient = Eigen::Vector3d::Zero();
  Eigen::Vector2d offset = Eigen::Vector2d::Zero();
};

class ResidentStep {
 public:
  virtual ~ResidentStep() = default;
  virtual std::string name() const = 0;
  // Makes the surfels and the groups' moments resident (a group with no moments yet starts from zeros).
  virtual void Load(const splat::Surfels<float>& surfels,
                    const std::array<const AdamGroup*, kResidentGroups>& groups) = 0;
  // Copies them back (checkpoints, exports): the surfels and each group's m and v.
  virtual void Store(splat::Surfels<float>* surfels,
                     const std::array<AdamGroup*, kResidentGroups>& groups) const = 0;
  virtual int size() const = 0;
  // The mean altitude of the surfels (the novel cameras' target altitude).
  virtual double MeanAltitude() = 0;
  // The training view's renders, losses and backward into the resident gradient (zeroed first), the opacity
  // entropy on the surfels it reaches, and the view's densification statistics.
  virtual ResidentViewResult TrainView(const ResidentViewPlan& plan) = 0;
  // L_refine on the novel camera with its gradient added to the resident one (MultiscaleOptions::own_step false).
  virtual double AddRefineLoss(const splat::AffineCamera& novel) = 0;
  // Adam on the five surfel groups with the resident gradient: k[g] null for a group that takes no step; the
  // albedo clamped after its step.
  virtual void ApplySurfelStep(const std::array<const AdamStepConstants*, 5>& k) = 0;
  // L_refine's own step (RefineStep): its gradient, then the refine groups' steps on the rows it reaches.
  virtual double RefineStep(const splat::AffineCamera& novel, const std::array<AdamStepConstants, 4>& k) = 0;
  // GradientDensify::StepEnd on the resident statistics (iteration = iterations done), draws from *rng.
  virtual void DensifyStepEnd(int iteration, bool last_iteration, int initial_surfels, Rng* rng) = 0;
  // Drops the densification statistics (on loading a checkpoint).
  virtual void ResetStats() = 0;
  // Drops the views' images it keeps (the trainer's views changed: Trainer::SetExtraViews).
  virtual void ForgetViews() = 0;
};

template <class E>
class ResidentStepOn final : public ResidentStep {
  template <typename T>
  using Buffer = typename E::template Buffer<T>;

 public:
  ResidentStepOn(std::string name, const OptimiseOptions& options, double depth_unit_m)
      : name_(std::move(name)), opt_(options), depth_unit_m_(depth_unit_m) {}

  E& executor() { return ex_; }
  std::string name() const override { return name_; }
  int size() const override { return n_; }

  void Load(const splat::Surfels<float>& s, const std::array<const AdamGroup*, kResidentGroups>& groups) override {
    n_ = s.size();
    c_ = s.channels();
    float* p = Surfels(cur_).Get(Floats(n_));
    const std::size_t n = std::size_t(n_);
    ex_.Copy(p, s.means_in_tile.data(), 3 * n * sizeof(float));
    ex_.Copy(p + 3 * n, s.quats.data(), 4 * n * sizeof(float));
    ex_.Copy(p + 7 * n, s.log_scales.data(), 2 * n * sizeof(float));
    ex_.Copy(p + 9 * n, s.opacity_logits.data(), n * sizeof(float));
    ex_.Copy(p + 10 * n, s.features.data(), n * std::size_t(c_) * sizeof(float));
    for (int g = 0; g < kResidentGroups; ++g) {
      const std::size_t count = n * std::size_t(Width(g));
      double* m = Moments(cur_, g, 0).Get(count);
      double* v = Moments(cur_, g, 1).Get(count);
      const AdamGroup* a = groups[std::size_t(g)];
      if (a != nullptr && a->m.size() == count) {
        ex_.Copy(m, a->m.data(), count * sizeof(double));
        ex_.Copy(v, a->v.data(), count * sizeof(double));
      } else {
        ex_.Launch(static_cast<long long>(count), step_kernels::Fill<double>{m, 0.0});
        ex_.Launch(static_cast<long long>(count), step_kernels::Fill<double>{v, 0.0});
      }
    }
    ResetStats();
    // The views' images stay (they do not depend on the surfels).
  }

  void Store(splat::Surfels<float>* s, const std::array<AdamGroup*, kResidentGroups>& groups) const override {
    s->Resize(n_, c_);
    const float* p = Surfels(cur_).data();
    const std::size_t n = std::size_t(n_);
    ex_.Copy(s->means_in_tile.data(), p, 3 * n * sizeof(float));
    ex_.Copy(s->quats.data(), p + 3 * n, 4 * n * sizeof(float));
    ex_.Copy(s->log_scales.data(), p + 7 * n, 2 * n * sizeof(float));
    ex_.Copy(s->opacity_logits.data(), p + 9 * n, n * sizeof(float));
    ex_.Copy(s->features.data(), p + 10 * n, n * std::size_t(c_) * sizeof(float));
    for (int g = 0; g < kResidentGroups; ++g) {
      AdamGroup* a = groups[std::size_t(g)];
      if (a == nullptr) continue;
      const std::size_t count = n * std::size_t(Width(g));
      a->m.resize(count);
      a->v.resize(count);
      ex_.Copy(a->m.data(), Moments(cur_, g, 0).data(), count * sizeof(double));
      ex_.Copy(a->v.data(), Moments(cur_, g, 1).data(), count * sizeof(double));
    }
  }

  double MeanAltitude() override {
    if (n_ == 0) return 0.0;
    double* t = values_.Get(std::size_t(n_));
    ex_.Launch(n_, step_kernels::MeanZTerm{Arrays().means, t});
    return ex_.Sum(t, n_, n_) / double(n_);
  }

  void ResetStats() override {
    const std::size_t n = std::size_t(n_);
    ex_.Launch(n_, step_kernels::Fill<double>{stats_sum_.Get(n), 0.0});
    ex_.Launch(n_, step_kernels::Fill<int>{stats_count_.Get(n), 0});
  }

  void ForgetViews() override { views_.clear(); }

  ResidentViewResult TrainView(const ResidentViewPlan& plan) override {
    const LossWeights& w = opt_.weights;
    const splat::AffineCamera& cam = plan.camera;
    const long long npix = static_cast<long long>(cam.width) * cam.height;
    const std::size_t up = std::size_t(npix);
    const ViewImages& images = ViewImagesOf(plan);
    const float* target = images.target.data();
    const float* mask = plan.data->mask.empty() ? nullptr : images.mask.data();
    const float* mono = plan.depth && !plan.data->mono_depth.empty() ? images.mono.data() : nullptr;
    ZeroGrads();
    ResidentViewResult r;
    const splat::SurfelArrays s = Arrays();
    const GeometryWeights gw{w.norm, w.dist, plan.depth ? w.depth : 0.0};
    float* dR = dR_.Get(3 * up);
    // The view's raw statistics (GradientDensify::BeforeBackward).
    splat::DensifyStatArrays view_stats{nullptr, nullptr};
    if (plan.densify_stats) {
      view_stats.grad2d_norm_sum = view_sum_.Get(std::size_t(n_));
      view_stats.visible_count = view_count_.Get(std::size_t(n_));
      ex_.Launch(n_, step_kernels::Fill<double>{view_stats.grad2d_norm_sum, 0.0});
      ex_.Launch(n_, step_kernels::Fill<int>{view_stats.visible_count, 0});
    }
    GeometryLosses geometry;
    if (opt_.shadows) {
      splat::ImageFormationOptions fo = ImageFormationOptionsOf(opt_);
      fo.geometry_outputs = plan.geometry;
      splat::RenderSatelliteViewOn(ex_, s, cam, plan.sun, plan.radiometry, fo, &view_);
      const float* R = view_.rendered.data();
      r.loss_img = ex_.ImageLoss(R, target, mask, 3, cam.height, cam.width, w.ssim, dR);
      ex_.Launch(3 * npix, step_kernels::Scale{dR, w.img});
      float* dV = nullptr;
      if (w.shadow > 0) {
        dV = dV_.Get(up);
        r.loss_shadow = ex_.PerPixelMean(kernels::PerPixelLoss::kShadowEntropy, view_.visibility.data(), mask, 1,
                                         cam.height, cam.width, dV);
        ex_.Launch(npix, step_kernels::Scale{dV, w.shadow});
      }
      r.psnr = PsnrOf(R, target, mask, 3, cam);
      splat::ImagePointers<const float> og;
      if (plan.geometry) {
        GeometryOn(view_.depth.data(), view_.alpha.data(), view_.normal.data(), view_.distortion.data(), cam, gw,
                   mono, mask, &geometry);
        og = GeometryGrads();
      }
      const splat::SatelliteViewSums sums = splat::RenderSatelliteViewBackwardAddOn(
          ex_, s, plan.radiometry, fo, view_, dR, dV, plan.geometry ? &og : nullptr, Grads(),
          plan.densify_stats ? &view_stats : nullptr);
      r.gain = sums.gain;
      r.bias = sums.bias;
      r.ambient = sums.ambient;
      r.offset = sums.b_main + sums.b_sun;
    } else {
      splat::RenderOptions ro = plan.geometry ? GeometryRenderOptions() : splat::RenderOptions{};
      ro.features = true;
      splat::ImagePointers<float> out;
      out.features = features_.Get(up * std::size_t(c_));
      if (plan.geometry) {
        out.depth = depth_.Get(up);
        out.alpha = alpha_.Get(up);
        out.normal = normal_.Get(3 * up);
        out.distortion = distortion_.Get(up);
      }
      ex_.Render(s, cam, ro, out, &state_);
      float* R = corrected_.Get(3 * up);
      step_kernels::CorrectedAlbedo ca{out.features, R, npix, {}, {}};
      RadiometryArrays(plan.radiometry, ca.gain, ca.bias);
      ex_.Launch(npix, ca);
      r.loss_img = ex_.ImageLoss(R, target, mask, 3, cam.height, cam.width, w.ssim, dR);
      ex_.Launch(3 * npix, step_kernels::Scale{dR, w.img});
      r.psnr = PsnrOf(R, target, mask, 3, cam);
      splat::ImagePointers<const float> og;
      if (plan.geometry) {
        GeometryOn(out.depth, out.alpha, out.normal, out.distortion, cam, gw, mono, mask, &geometry);
        og = GeometryGrads();
      }
      float* g_features = g_features_.Get(up * std::size_t(c_));
      if (c_ > 3) ex_.Launch((c_ - 3) * npix, step_kernels::Fill<float>{g_features + 3 * up, 0.0f});
      double* terms = values_.Get(12 * up + up);
      step_kernels::CorrectedAlbedoBackward cb{out.features, dR, g_features, terms, npix, {}};
      double unused[3];
      RadiometryArrays(plan.radiometry, cb.gain, unused);
      ex_.Launch(npix, cb);
      double* column = terms + 12 * up;
      double sums[12];
      for (int k = 0; k < 12; ++k) {
        ex_.Launch(npix, step_kernels::Column{terms, column, 12, k});
        sums[k] = ex_.Sum(column, npix, cam.width);
      }
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) r.gain(i, j) = sums[3 * i + j];
        r.bias[i] = sums[9 + i];
      }
      og.features = g_features;
      r.offset =
          ex_.RenderBackwardAdd(s, cam, ro, state_, og, Grads(), plan.densify_stats ? &view_stats : nullptr);
    }
    if (plan.densify_stats) {
      ex_.Launch(n_, kernels::AccumulateViewStats{view_stats.grad2d_norm_sum, view_stats.visible_count,
                                                  plan.loss_pixels, opt_.densification.reference_image_px,
                                                  stats_sum_.data(), stats_count_.data()});
    }
    r.loss_norm = geometry.norm;
    r.loss_dist = geometry.dist;
    r.loss_depth = geometry.depth;
    if (w.ent > 0) r.loss_ent = AddOpacityEntropy(w.ent, /*all=*/false);
    return r;
  }

  double AddRefineLoss(const splat::AffineCamera& novel) override {
    // RefineLoss: L_refine's gradient in its own buffer, then added to the step's.
    float* main = Grads().means;
    float* own = refine_grads_.Get(Floats(n_));
    const double l = RefineLossInto(novel, own);
    ex_.Launch(static_cast<long long>(Floats(n_)), splat::image_formation_detail::AddFn{own, main});
    return l;
  }

  void ApplySurfelStep(const std::array<const AdamStepConstants*, 5>& k) override {
    const splat::SurfelArrays s = Arrays();
    const step_kernels::GradRows g = GradRowsOf(Grads());
    float* params[5] = {const_cast<float*>(s.means), const_cast<float*>(s.quats), const_cast<float*>(s.log_scales),
                        const_cast<float*>(s.opacity_logits), const_cast<float*>(s.features)};
    const float* grads[5] = {g.means, g.quats, g.log_scales, g.opacity_logits, g.features};
    for (int gi = 0; gi < 5; ++gi) {
      if (k[std::size_t(gi)] == nullptr) continue;
      const long long count = static_cast<long long>(n_) * Width(gi);
      ex_.Launch(count, step_kernels::AdamStep{params[gi], grads[gi], Moments(cur_, gi, 0).data(),
                                               Moments(cur_, gi, 1).data(), 1, nullptr, *k[std::size_t(gi)]});
    }
    if (k[4] != nullptr) ex_.Launch(static_cast<long long>(n_) * c_, step_kernels::ClampUnit{params[4]});
  }

  double RefineStep(const splat::AffineCamera& novel, const std::array<AdamStepConstants, 4>& k) override {
    float* g = refine_grads_.Get(Floats(n_));
    const double l = RefineLossInto(novel, g);
    const splat::SurfelArrays s = Arrays();
    const step_kernels::GradRows gr = GradRowsOf(GradArraysAt(g));
    float* params[4] = {const_cast<float*>(s.means), const_cast<float*>(s.quats), const_cast<float*>(s.log_scales),
                        const_cast<float*>(s.opacity_logits)};
    const float* grads[4] = {gr.means, gr.quats, gr.log_scales, gr.opacity_logits};
    const bool all_opacities = opt_.refine.entropy_all && opt_.weights.refine_ent > 0;
    for (int gi = 0; gi < 4; ++gi) {
      const int width = Width(gi);
      const char* active = gi == 3 && all_opacities ? nullptr : reached_.data();
      ex_.Launch(static_cast<long long>(n_) * width,
                 step_kernels::AdamStep{params[gi], grads[gi], Moments(cur_, 5 + gi, 0).data(),
                                        Moments(cur_, 5 + gi, 1).data(), width, active, k[std::size_t(gi)]});
    }
    return l;
  }

  void DensifyStepEnd(int iteration, bool last_iteration, int initial_surfels, Rng* rng) override {
    const DensifyOptions& o = opt_.densification;
    if (iteration % o.every != 0) return;
    if (!(iteration >= o.start && iteration <= o.stop && !last_iteration)) {
      ResetStats();
      return;
    }
    const long long n = n_;
    const std::size_t un = std::size_t(n);
    const splat::SurfelArrays s = Arrays();
    signed char* choice = choice_.Get(un);
    int* source_of = source_of_.Get(2 * un);
    const kernels::DensifyPlanCounts counts =
        ex_.DensifyPlan(n, s.opacity_logits, s.log_scales, stats_sum_.data(), stats_count_.data(),
                        DensifyRuleOf(o), static_cast<long long>(o.max_growth * initial_surfels), choice,
                        flags_.Get(3 * un), positions_.Get(3 * un), source_of);
    // The split offsets' draws in GradientDensify's order: per split surfel, per child, v then u.
    std::vector<double> draws(4 * std::size_t(counts.split));
    for (std::size_t k = 0; k < draws.size(); ++k) draws[k] = rng->Normal(0, 1);
    double* d_draws = draws_.Get(draws.size() + 1);
    ex_.Copy(d_draws, draws.data(), draws.size() * sizeof(double));
    const long long rows = counts.rows();
    const int next = 1 - cur_;
    float* out = Surfels(next).Get(Floats(int(rows)));
    kernels::SurfelArrays in_rows{const_cast<float*>(s.means),      const_cast<float*>(s.quats),
                                  const_cast<float*>(s.log_scales), const_cast<float*>(s.opacity_logits),
                                  const_cast<float*>(s.features),   c_};
    const std::size_t ur = std::size_t(rows);
    kernels::SurfelArrays out_rows{out, out + 3 * ur, out + 7 * ur, out + 9 * ur, out + 10 * ur, c_};
    ex_.Launch(rows,
               kernels::ApplyDensifyPlan{in_rows, out_rows, choice, source_of, d_draws, counts.kept, counts.cloned,
                                         counts.split, static_cast<float>(std::log(o.split_scale_divisor))});
    for (int g = 0; g < kResidentGroups; ++g) {
      const int width = Width(g);
      for (int mv = 0; mv < 2; ++mv) {
        double* dst = Moments(next, g, mv).Get(ur * std::size_t(width));
        ex_.Launch(rows * width,
                   kernels::ApplyDensifyMoments{Moments(cur_, g, mv).data(), dst, source_of, counts.kept, width});
      }
    }
    cur_ = next;
    n_ = int(rows);
    ResetStats();
  }

 private:
  // Floats of n surfels' parameters (and of their gradient): means 3, quats 4, scales 2, logit 1, features C.
  std::size_t Floats(int n) const { return std::size_t(n) * std::size_t(10 + c_); }
  // A group's values per surfel.
  int Width(int g) const {
    constexpr int widths[kResidentGroups] = {3, 4, 2, 1, 0, 3, 4, 2, 1};
    return g == 4 ? c_ : widths[g];
  }
  Buffer<float>& Surfels(int which) { return surfels_[which]; }
  const Buffer<float>& Surfels(int which) const { return surfels_[which]; }
  Buffer<double>& Moments(int which, int group, int mv) { return moments_[which][group][mv]; }
  const Buffer<double>& Moments(int which, int group, int mv) const { return moments_[which][group][mv]; }

  splat::SurfelArrays Arrays() const {
    const float* p = Surfels(cur_).data();
    const std::size_t n = std::size_t(n_);
    return {n_, c_, p, p + 3 * n, p + 7 * n, p + 9 * n, p + 10 * n};
  }
  splat::GradArrays GradArraysAt(float* g) const {
    const std::size_t n = std::size_t(n_);
    return {g, g + 3 * n, g + 7 * n, g + 9 * n, g + 10 * n, nullptr, nullptr};
  }
  splat::GradArrays Grads() { return GradArraysAt(grads_.Get(Floats(n_))); }
  step_kernels::GradRows GradRowsOf(const splat::GradArrays& g) const {
    return {g.means, g.quats, g.log_scales, g.opacity_logits, g.features, c_};
  }
  void ZeroGrads() {
    ex_.Launch(static_cast<long long>(Floats(n_)), step_kernels::Fill<float>{grads_.Get(Floats(n_)), 0.0f});
  }

  static void RadiometryArrays(const splat::Radiometry& r, double gain[9], double bias[3]) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) gain[3 * i + j] = r.gain(i, j);
      bias[i] = r.bias[i];
    }
  }

  // A view's target, mask and mono depth in E's memory, uploaded at the view's first step and kept: the views
  // cross to the device once, not every step.
  struct ViewImages {
    Buffer<float> target, mask, mono;
  };
  const ViewImages& ViewImagesOf(const ResidentViewPlan& plan) {
    const std::size_t k = std::size_t(plan.view);
    if (views_.size() <= k) views_.resize(k + 1);
    if (views_[k] != nullptr) return *views_[k];
    auto images = std::make_unique<ViewImages>();
    const TrainingView& v = *plan.data;
    const auto upload = [&](Buffer<float>* b, const splat::Image<float>& img) {
      if (!img.empty()) ex_.Copy(b->Get(img.data.size()), img.data.data(), img.data.size() * sizeof(float));
    };
    upload(&images->target, v.target);
    upload(&images->mask, v.mask);
    upload(&images->mono, v.mono_depth);
    views_[k] = std::move(images);
    return *views_[k];
  }

  // Psnr (trainer.h) of `planes` planes of the camera's pixels, its squared errors summed per image row.
  double PsnrOf(const float* a, const float* b, const float* mask, int planes, const splat::AffineCamera& cam) {
    const long long npix = static_cast<long long>(cam.width) * cam.height, n = planes * npix;
    double* t = values_.Get(std::size_t(n) + std::size_t(npix));
    ex_.Launch(n, step_kernels::SquaredError{a, b, mask, npix, t});
    const double se = ex_.Sum(t, n, cam.width);
    double count = double(n);
    if (mask != nullptr) {
      double* mw = t + n;
      ex_.Launch(npix, step_kernels::MaskWeight{mask, mw});
      count = ex_.Sum(mw, npix, npix) * planes;
    }
    const double mse = se / std::max(1.0, count);
    return mse > 0 ? -10.0 * std::log10(mse) : 99.0;
  }

  // GeometryTermsOnOutputs (geometry_terms.h) on a render's raw altitude blend, alpha, normal and distortion:
  // the losses into *losses, their gradients written into og_* (GeometryGrads()).
  void GeometryOn(const float* depth, const float* alpha, const float* normal, const float* distortion,
                  const splat::AffineCamera& cam, const GeometryWeights& w, const float* mono, const float* mask,
                  GeometryLosses* losses) {
    *losses = GeometryLosses{};
    const long long npix = static_cast<long long>(cam.width) * cam.height;
    const std::size_t up = std::size_t(npix);
    float* og_depth = og_depth_.Get(up);
    float* og_alpha = og_alpha_.Get(up);
    float* og_normal = og_normal_.Get(3 * up);
    float* og_dist = og_dist_.Get(up);
    float* g_alt = g_alt_.Get(up);
    for (float* p : {og_depth, og_alpha, og_dist, g_alt}) ex_.Launch(npix, step_kernels::Fill<float>{p, 0.0f});
    ex_.Launch(3 * npix, step_kernels::Fill<float>{og_normal, 0.0f});
    const float eps = static_cast<float>(splat::kAltitudeAlphaEps);
    const float* altitude = depth;
    if (opt_.normalise_altitude) {
      float* a = surface_alt_.Get(up);
      ex_.Launch(npix, splat::image_formation_detail::NormaliseByAlphaFn<float>{depth, alpha, a, eps});
      altitude = a;
    }
    float* t1 = tmp1_.Get(3 * up);
    float* t2 = tmp2_.Get(up);
    float* t3 = tmp3_.Get(up);
    if (w.norm > 0) {
      losses->norm = ex_.NormalConsistency(normal, alpha, altitude, mask, cam.height, cam.width,
                                           NormalGeometryOf("optim::ResidentStep", cam), t1, t2, t3);
      ex_.Launch(3 * npix, step_kernels::WeightedAdd{og_normal, t1, w.norm});
      ex_.Launch(npix, step_kernels::WeightedAdd{og_alpha, t2, w.norm});
      ex_.Launch(npix, step_kernels::WeightedAdd{g_alt, t3, w.norm});
    }
    if (w.dist > 0) {
      const double dz = cam.ViewDirection().z();
      double scale = 1.0 / std::max(kMinViewDirectionZ2, dz * dz);
      if (opt_.distortion_ndc) scale /= depth_unit_m_ * depth_unit_m_;
      losses->dist = scale * ex_.PerPixelMean(kernels::PerPixelLoss::kDistortion, distortion, mask, 1, cam.height,
                                              cam.width, t2);
      ex_.Launch(npix, step_kernels::WeightedAdd{og_dist, t2, w.dist * scale});
    }
    if (mono != nullptr && w.depth > 0) {
      Eigen::Matrix3d M;
      M << cam.W, Eigen::RowVector3d(0, 0, 1);
      const Eigen::RowVector3d c = cam.ViewDirection().transpose() * M.inverse();
      ex_.Launch(npix, step_kernels::ViewDepth{altitude, t2, cam.width, c[0], c[1], c[2], cam.b.x(), cam.b.y()});
      losses->depth = ex_.PearsonDepth(t2, mono, mask, cam.height, cam.width, t3);
      ex_.Launch(npix, step_kernels::WeightedAdd{g_alt, t3, w.depth * c[2]});
    }
    if (opt_.normalise_altitude) {
      ex_.Launch(npix, splat::image_formation_detail::NormaliseByAlphaBackwardFn<float, true>{
                           altitude, alpha, g_alt, og_depth, og_alpha, eps});
    } else {
      ex_.Launch(npix, splat::image_formation_detail::AddFn{g_alt, og_depth});
    }
  }
  splat::ImagePointers<const float> GeometryGrads() const {
    splat::ImagePointers<const float> og;
    og.depth = og_depth_.data();
    og.alpha = og_alpha_.data();
    og.normal = og_normal_.data();
    og.distortion = og_dist_.data();
    return og;
  }

  // The opacity entropy's gradient w H'(alpha) added to the resident gradient on the surfels it reaches (all:
  // every surfel); returns the entropy.
  double AddOpacityEntropy(double w, bool all) { return AddOpacityEntropyInto(w, all, Grads()); }
  double AddOpacityEntropyInto(double w, bool all, const splat::GradArrays& g) {
    const splat::SurfelArrays s = Arrays();
    char* reached = reached_.Get(std::size_t(n_));
    ex_.Launch(n_, step_kernels::Reached{GradRowsOf(g), reached});
    float* go = tmp_logits_.Get(std::size_t(n_));
    const double l = ex_.OpacityEntropy(s.opacity_logits, std::size_t(n_), go);
    ex_.Launch(
        n_, step_kernels::AddWhereReached{g.opacity_logits, go, all ? nullptr : reached, static_cast<float>(w)});
    return l;
  }

  // RefineLossAndReach (multiscale.cc): L_refine's gradient written into g (Floats(n) values), reached_ set.
  double RefineLossInto(const splat::AffineCamera& novel, float* g) {
    const LossWeights& w = opt_.weights;
    ex_.Launch(static_cast<long long>(Floats(n_)), step_kernels::Fill<float>{g, 0.0f});
    const splat::GradArrays ga = GradArraysAt(g);
    const GeometryWeights gw{w.refine_norm, w.refine_dist, 0.0};
    double l = 0;
    if (AnyGeometryTerm(gw)) {
      splat::RenderOptions ro = GeometryRenderOptions();
      const long long npix = static_cast<long long>(novel.width) * novel.height;
      const std::size_t up = std::size_t(npix);
      splat::ImagePointers<float> out;
      out.depth = depth_.Get(up);
      out.alpha = alpha_.Get(up);
      out.normal = normal_.Get(3 * up);
      out.distortion = distortion_.Get(up);
      ex_.Render(Arrays(), novel, ro, out, &state_);
      GeometryLosses gl;
      GeometryOn(out.depth, out.alpha, out.normal, out.distortion, novel, gw, nullptr, nullptr, &gl);
      l = gw.norm * gl.norm + gw.dist * gl.dist;
      ex_.RenderBackwardAdd(Arrays(), novel, ro, state_, GeometryGrads(), ga, nullptr);
    }
    char* reached = reached_.Get(std::size_t(n_));
    ex_.Launch(n_, step_kernels::Reached{GradRowsOf(ga), reached});
    if (w.refine_ent > 0) {
      float* go = tmp_logits_.Get(std::size_t(n_));
      const double ent = ex_.OpacityEntropy(Arrays().opacity_logits, std::size_t(n_), go);
      ex_.Launch(n_,
                 step_kernels::AddWhereReached{ga.opacity_logits, go, opt_.refine.entropy_all ? nullptr : reached,
                                               static_cast<float>(w.refine_ent)});
      l += w.refine_ent * ent;
    }
    return l;
  }

  // Floor of d_z^2 in the distortion's conversion (geometry_terms.cc).
  static constexpr double kMinViewDirectionZ2 = 1e-6;

  std::string name_;
  OptimiseOptions opt_;
  double depth_unit_m_;
  mutable E ex_;
  int n_ = 0, c_ = 0, cur_ = 0;
  std::vector<std::unique_ptr<ViewImages>> views_;  // by the trainer's epoch index
  Buffer<float> surfels_[2];
  Buffer<double> moments_[2][kResidentGroups][2];
  Buffer<float> grads_, refine_grads_;
  Buffer<double> stats_sum_, view_sum_, values_, draws_;
  Buffer<int> stats_count_, view_count_, source_of_, flags_;
  Buffer<long long> positions_;
  Buffer<signed char> choice_;
  Buffer<char> reached_;
  Buffer<float> dR_, dV_, features_, depth_, alpha_, normal_, distortion_, corrected_, g_features_, og_depth_,
      og_alpha_, og_normal_, og_dist_, g_alt_, surface_alt_, tmp1_, tmp2_, tmp3_, tmp_logits_;
  typename E::RasterState state_;
  splat::SatelliteViewOn<E> view_;
};

}  // namespace satsplat::optim
