#include "jobs/config.h"

#include <fmt/format.h>
#include <toml++/toml.h>

#include <algorithm>
#include <limits>
#include <sstream>
#include <variant>

#include "compute/backend_choice.h"
#include "geo/wgs84.h"
#include "jobs/stages/registry.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::jobs {
namespace {

using Value = std::variant<bool, std::int64_t, double, std::string>;

struct Field {
  std::string key;
  std::string doc;
  std::function<void(JobConfig&, const Value&)> set;
  std::function<Value(const JobConfig&)> get;
};

// The value as a number, or Error. Ranges are the options structs' Check() (util/options.h).
double Number(const Value& v) {
  if (auto* d = std::get_if<double>(&v)) return *d;
  if (auto* i = std::get_if<std::int64_t>(&v)) return double(*i);
  Fail("expects a number");
}

// The value as an int, or Error.
int Integer(const Value& v) {
  auto* i = std::get_if<std::int64_t>(&v);
  if (!i) Fail("expects an integer");
  if (*i < std::numeric_limits<int>::min() || *i > std::numeric_limits<int>::max()) {
    Fail("expects an integer of at most {} in magnitude, got {}", std::numeric_limits<int>::max(), *i);
  }
  return int(*i);
}

template <typename T>
Field Make(std::string key, std::string doc, T JobConfig::*section, double T::*member) {
  return {std::move(key), std::move(doc), [=](JobConfig& c, const Value& v) { (c.*section).*member = Number(v); },
          [=](const JobConfig& c) { return Value((c.*section).*member); }};
}

template <typename T>
Field MakeInt(std::string key, std::string doc, T JobConfig::*section, int T::*member) {
  return {std::move(key), std::move(doc), [=](JobConfig& c, const Value& v) { (c.*section).*member = Integer(v); },
          [=](const JobConfig& c) { return Value(std::int64_t((c.*section).*member)); }};
}

template <typename T>
Field MakeBool(std::string key, std::string doc, T JobConfig::*section, bool T::*member) {
  return {std::move(key), std::move(doc),
          [=](JobConfig& c, const Value& v) {
            auto* b = std::get_if<bool>(&v);
            if (!b) Fail("expects true or false");
            (c.*section).*member = *b;
          },
          [=](const JobConfig& c) { return Value((c.*section).*member); }};
}

// Fields nested one level deeper (optimise.weights.*, optimise.lr.*, ...).
template <typename S>
Field MakeNested(std::string key, std::string doc, S optim::OptimiseOptions::*sub, double S::*member) {
  return {std::move(key), std::move(doc),
          [=](JobConfig& c, const Value& v) { (c.optimise.*sub).*member = Number(v); },
          [=](const JobConfig& c) { return Value((c.optimise.*sub).*member); }};
}

template <typename S>
Field MakeNestedInt(std::string key, std::string doc, S optim::OptimiseOptions::*sub, int S::*member) {
  return {std::move(key), std::move(doc),
          [=](JobConfig& c, const Value& v) { (c.optimise.*sub).*member = Integer(v); },
          [=](const JobConfig& c) { return Value(std::int64_t((c.optimise.*sub).*member)); }};
}

template <typename S>
Field MakeNestedBool(std::string key, std::string doc, S optim::OptimiseOptions::*sub, bool S::*member) {
  return {std::move(key), std::move(doc),
          [=](JobConfig& c, const Value& v) {
            auto* b = std::get_if<bool>(&v);
            if (!b) Fail("expects true or false");
            (c.optimise.*sub).*member = *b;
          },
          [=](const JobConfig& c) { return Value((c.optimise.*sub).*member); }};
}

template <typename T>
Field MakeString(std::string key, std::string doc, T JobConfig::*section, std::string T::*member) {
  return {std::move(key), std::move(doc),
          [=](JobConfig& c, const Value& v) {
            auto* str = std::get_if<std::string>(&v);
            if (!str) Fail("expects a string");
            (c.*section).*member = *str;
          },
          [=](const JobConfig& c) { return Value((c.*section).*member); }};
}

// The refine stage's sampler fields (refine.*).
Field MakeSampler(std::string key, std::string doc, double refine::SamplerOptions::*member) {
  return {std::move(key), std::move(doc),
          [=](JobConfig& c, const Value& v) { c.refine.sampler.*member = Number(v); },
          [=](const JobConfig& c) { return Value(c.refine.sampler.*member); }};
}

Field MakeSamplerInt(std::string key, std::string doc, int refine::SamplerOptions::*member) {
  return {std::move(key), std::move(doc),
          [=](JobConfig& c, const Value& v) { c.refine.sampler.*member = Integer(v); },
          [=](const JobConfig& c) { return Value(std::int64_t(c.refine.sampler.*member)); }};
}

const std::vector<Field>& Fields() {
  using R = refine::RefineOptions;
  using S = refine::SamplerOptions;
  using O = optim::OptimiseOptions;
  using W = optim::LossWeights;
  using L = optim::LearningRates;
  using D = optim::DensifyOptions;
  using M = optim::MultiscaleOptions;
  static const std::vector<Field> fields = {
      MakeString(
          "initialise.method",
          "initial DSM: stereo (the stereo stage, from the images), dsm (initialise.dsm) or auto (stereo when "
          "initialise.dsm is empty)",
          &JobConfig::initialise, &InitialiseConfig::method),
      MakeString("initialise.dsm",
                 "initial DSM GeoTIFF (photogrammetric; ASP/s2p or synth's init/); relative to the TOML file that "
                 "sets it, or to the working directory on the command line",
                 &JobConfig::initialise, &InitialiseConfig::dsm),
      Make("initialise.samples_per_flat_cell", "surfels per flat DSM cell (area-weighted sampling)",
           &JobConfig::initialise, &InitialiseConfig::samples_per_flat_cell),
      Make("initialise.scale_per_spacing", "surfel std over the sample spacing", &JobConfig::initialise,
           &InitialiseConfig::scale_per_spacing),
      MakeBool("initialise.fill_holes", "fill the DSM's holes from their rims before sampling (satsplat)",
               &JobConfig::initialise, &InitialiseConfig::fill_holes),
      MakeBool("initialise.ground_candidates",
               "flat candidate surfels at the local ground under steep raised DSM cells (satsplat)",
               &JobConfig::initialise, &InitialiseConfig::ground_candidates),
      Make("initialise.ground_window_m", "window for the local ground level of the candidates, m",
           &JobConfig::initialise, &InitialiseConfig::ground_window_m),
      Make("initialise.ground_candidate_opacity", "initial opacity of the ground candidates",
           &JobConfig::initialise, &InitialiseConfig::ground_candidate_opacity),
      Make("initialise.ground_upper_opacity", "initial opacity of the DSM surfels over the ground candidates",
           &JobConfig::initialise, &InitialiseConfig::ground_upper_opacity),
      Make("initialise.ground_candidate_min_slope_deg", "DSM slope from which a cell gets a ground candidate, deg",
           &JobConfig::initialise, &InitialiseConfig::ground_candidate_min_slope_deg),
      MakeInt("initialise.max_samples_per_cell", "cap of surfels per steep DSM cell", &JobConfig::initialise,
              &InitialiseConfig::max_samples_per_cell),
      MakeInt("stereo.max_pairs", "stereo pairs at most per tile (issue 13: 10)", &JobConfig::stereo,
              &StereoConfig::max_pairs),
      Make("stereo.gsd_m", "stereo DSM cell, metres (the DFC2019 grid: 0.5)", &JobConfig::stereo,
           &StereoConfig::gsd_m),
      Make("stereo.margin_m", "the stereo DSM covers the tile grown by this on each side, metres (satsplat)",
           &JobConfig::stereo, &StereoConfig::margin_m),
      Make("stereo.heights_lo_m",
           "lowest ellipsoidal height of the scene, metres; with stereo.heights_hi_m both 0: the plan's, else the "
           "metadata's, else the RPC offset +- 100 m",
           &JobConfig::stereo, &StereoConfig::heights_lo_m),
      Make("stereo.heights_hi_m", "highest ellipsoidal height of the scene, metres (see stereo.heights_lo_m)",
           &JobConfig::stereo, &StereoConfig::heights_hi_m),
      Make("stereo.min_intersection_deg", "smallest intersection angle of a stereo pair, deg (paper: 5)",
           &JobConfig::stereo, &StereoConfig::min_intersection_deg),
      Make("stereo.max_intersection_deg", "largest intersection angle of a stereo pair, deg (paper: 30)",
           &JobConfig::stereo, &StereoConfig::max_intersection_deg),
      MakeBool("stereo.adjust_biases", "RPC bias adjustment from the tie points before matching",
               &JobConfig::stereo, &StereoConfig::adjust_biases),
      Make("stereo.bias_cauchy_px",
           "scale of the bias adjustment's second robust solve (Cauchy), pixels; 0: Huber alone (satsplat: 0.3)",
           &JobConfig::stereo, &StereoConfig::bias_cauchy_px),
      MakeInt("optimise.iterations", "iterations of the geometric optimisation (paper: 12,000)",
              &JobConfig::optimise, &O::iterations),
      MakeBool("optimise.shadows", "shadow casting (paper: on from the start)", &JobConfig::optimise, &O::shadows),
      MakeBool("optimise.multiscale", "multi-scale geometric refinement step per iteration (paper)",
               &JobConfig::optimise, &O::multiscale),
      MakeBool("optimise.depth_prior", "Pearson depth loss where depth maps are given (paper)",
               &JobConfig::optimise, &O::depth_prior),
      MakeInt("optimise.depth_prior_iterations", "iterations with the depth prior (paper: 3,000)",
              &JobConfig::optimise, &O::depth_prior_iterations),
      MakeInt("optimise.appearance_warmup", "first iterations updating appearance only (satsplat)",
              &JobConfig::optimise, &O::appearance_warmup),
      MakeBool("optimise.densify", "adaptive density control (paper)", &JobConfig::optimise, &O::densify),
      MakeBool("optimise.camera_offsets", "optimise a 2D translation per image", &JobConfig::optimise,
               &O::camera_offsets),
      MakeBool("optimise.distortion_ndc",
               "distortion on normalised depth (2DGS NDC), not metres squared (satsplat, issue 5)",
               &JobConfig::optimise, &O::distortion_ndc),
      MakeBool("optimise.normalise_altitude",
               "shadow test and normal consistency on blend / alpha, not the raw blend (satsplat, issue 5)",
               &JobConfig::optimise, &O::normalise_altitude),
      MakeBool("optimise.median_receiver",
               "shadow test on the median altitude of the main view, not the blend (satsplat, issue 14)",
               &JobConfig::optimise, &O::median_receiver),
      MakeBool("optimise.shadow_receiver_gradient",
               "diagnostic: false drops the shadow term's gradient on the receiver altitude (satsplat)",
               &JobConfig::optimise, &O::shadow_receiver_gradient),
      MakeBool("optimise.shadow_caster_gradient",
               "diagnostic: false drops the shadow term's gradient through the sun render (satsplat)",
               &JobConfig::optimise, &O::shadow_caster_gradient),
      Make("optimise.shadow_density", "rho of V = exp(-rho max(0, D_sun - A)) (paper: 0.4)", &JobConfig::optimise,
           &O::shadow_density),
      Make("optimise.shadow_bias_m",
           "epsilon of V = exp(-rho max(0, D_sun - A - epsilon)), metres: shadow-map depth bias (paper: 0)",
           &JobConfig::optimise, &O::shadow_bias_m),
      Make("optimise.sun_margin_factor", "sun view size over the main view (EOGS: 2)", &JobConfig::optimise,
           &O::sun_margin_factor),
      MakeNested("optimise.weights.img", "lambda_img (paper: 1.0)", &O::weights, &W::img),
      MakeNested("optimise.weights.depth", "lambda_depth (paper: 0.05)", &O::weights, &W::depth),
      MakeNested("optimise.weights.ssim", "lambda_ssim inside L_img (paper: 0.2)", &O::weights, &W::ssim),
      MakeNested("optimise.weights.ent", "lambda_ent, opacity entropy (paper: 0.05)", &O::weights, &W::ent),
      MakeNested("optimise.weights.shadow", "lambda_shadow, shadow entropy (paper: 0.01)", &O::weights,
                 &W::shadow),
      MakeNested("optimise.weights.norm", "lambda_norm, normal consistency (paper: 0.05)", &O::weights, &W::norm),
      MakeNested("optimise.weights.dist", "lambda_dist, distortion (paper: 0.05)", &O::weights, &W::dist),
      MakeNested("optimise.weights.refine_dist", "L_refine distortion weight (paper: 0.05)", &O::weights,
                 &W::refine_dist),
      MakeNested("optimise.weights.refine_norm", "L_refine normal weight (paper: 0.05)", &O::weights,
                 &W::refine_norm),
      MakeNested("optimise.weights.refine_ent", "L_refine opacity entropy weight (paper: 0.05)", &O::weights,
                 &W::refine_ent),
      MakeNested("optimise.lr.color_correction", "learning rate of C, c (paper: 1e-4)", &O::lr,
                 &L::color_correction),
      MakeNested("optimise.lr.colors", "learning rate of albedo (paper: 2.5e-3)", &O::lr, &L::colors),
      MakeNested("optimise.lr.ambient", "learning rate of L_a (paper: 1e-2)", &O::lr, &L::ambient),
      MakeNested("optimise.lr.means",
                 "learning rate of means at the start, metres (paper: 2.5e-2 in normalised units)", &O::lr,
                 &L::means),
      MakeNested("optimise.lr.means_final_ratio", "means learning rate at the end over the start (3DGS: 0.01)",
                 &O::lr, &L::means_final_ratio),
      MakeNested("optimise.lr.opacities", "learning rate of opacity logits (paper: 7.5e-2)", &O::lr,
                 &L::opacities),
      MakeNested("optimise.lr.rotations", "learning rate of quaternions (paper: 1e-3; satsplat holds them: 0)",
                 &O::lr, &L::rotations),
      MakeNested("optimise.lr.scales", "learning rate of log-scales (paper: 1e-3)", &O::lr, &L::scales),
      MakeNested("optimise.lr.camera_offsets", "learning rate of camera offsets, pixels", &O::lr,
                 &L::camera_offsets),
      MakeNestedInt("optimise.densification.every", "iterations between densifications (paper: 100)",
                    &O::densification, &D::every),
      MakeNestedInt("optimise.densification.start", "first densification (3DGS: 500)", &O::densification,
                    &D::start),
      MakeNestedInt("optimise.densification.stop", "last densification", &O::densification, &D::stop),
      MakeNested("optimise.densification.grad_threshold",
                 "mean screen gradient to densify, NDC of a reference_image_px image (3DGS: 2e-4)",
                 &O::densification, &D::grad_threshold),
      MakeNested("optimise.densification.reference_image_px",
                 "image size the gradient threshold refers to (the paper's DFC2019 crops: 800)", &O::densification,
                 &D::reference_image_px),
      MakeNested("optimise.densification.split_scale_m", "split above, clone below (metres)", &O::densification,
                 &D::split_scale_m),
      MakeNested("optimise.densification.prune_opacity", "prune below this opacity (paper: 5e-3)",
                 &O::densification, &D::prune_opacity),
      MakeNested("optimise.densification.max_growth", "surfel cap over the initial count", &O::densification,
                 &D::max_growth),
      MakeNestedInt("optimise.refine.image_size", "novel view size, pixels", &O::refine, &M::image_size),
      MakeNestedBool("optimise.refine.own_step",
                     "L_refine as its own Adam step with its own moments (true) or folded into the main step",
                     &O::refine, &M::own_step),
      MakeNestedBool("optimise.refine.entropy_all",
                     "L_refine's opacity entropy on every surfel (paper) or on the surfels the novel view reaches",
                     &O::refine, &M::entropy_all),
      MakeNested("optimise.refine.zoom_min", "novel view zoom, lower (paper: 4)", &O::refine, &M::zoom_min),
      MakeNested("optimise.refine.zoom_max", "novel view zoom, upper (paper: 6)", &O::refine, &M::zoom_max),
      MakeNested("optimise.refine.elevation_min_deg", "novel view elevation, lower (paper: 5)", &O::refine,
                 &M::elevation_min_deg),
      MakeNested("optimise.refine.elevation_max_deg", "novel view elevation, upper (paper: 86)", &O::refine,
                 &M::elevation_max_deg),
      MakeBool("refine.enabled", "the refine stage's generative refinement (false: it passes the model on)",
               &JobConfig::refine, &R::enabled),
      MakeInt("refine.cycles", "refinement cycles (paper: 5)", &JobConfig::refine, &R::cycles),
      MakeInt("refine.iterations", "iterations per refinement cycle (paper: 10,000)", &JobConfig::refine,
              &R::iterations),
      MakeInt("refine.pseudo_views", "pseudo views refined per cycle (paper: N_pseudo = 180)", &JobConfig::refine,
              &R::pseudo_views),
      MakeString("refine.worker",
                 "the worker's command line (docs/formats.md, \"The worker protocol\"); \"\": this satsplat's "
                 "`worker --backend classical`",
                 &JobConfig::refine, &R::worker),
      MakeString("refine.model_dir", "the worker's model folder, passed as --model (\"\": none)",
                 &JobConfig::refine, &R::model_dir),
      Make("refine.request_timeout_s", "seconds the worker may take per view", &JobConfig::refine,
           &R::request_timeout_s),
      MakeString("depth.worker",
                 "a worker with a `depth` op (e.g. \"python -m satsplat_worker --backend depth-anything-v2\") for "
                 "the depth maps of the images without depth/<image>.tif; \"\": none",
                 &JobConfig::depth, &DepthConfig::worker),
      MakeString("depth.model_dir", "the depth worker's model folder, passed as --model (\"\": none)",
                 &JobConfig::depth, &DepthConfig::model_dir),
      Make("depth.request_timeout_s", "seconds the depth worker may take per view", &JobConfig::depth,
           &DepthConfig::request_timeout_s),
      Make("refine.mix_ratio",
           "original images per epoch over their count, each pseudo view once (1: the paper's union of both)",
           &JobConfig::refine, &R::mix_ratio),
      MakeString("refine.colour_reference",
                 "colour space C a + c of the pseudo views: \"mean\" of the images' or an image's name (satsplat)",
                 &JobConfig::refine, &R::colour_reference),
      Make("refine.lr_means", "means learning rate in the refine stage, metres (paper: 2.5e-2 -> 1e-2, x 0.4)",
           &JobConfig::refine, &R::lr_means),
      MakeInt("refine.densification.start", "first densification of a cycle (paper: 2,000)", &JobConfig::refine,
              &R::densify_start),
      MakeInt("refine.densification.every", "iterations between densifications (paper: 2,000)", &JobConfig::refine,
              &R::densify_every),
      MakeBool("refine.multiscale", "the multi-scale step in the refine stage too (paper: geometric stage only)",
               &JobConfig::refine, &R::multiscale),
      {"refine.azimuth_sampling",
       "pseudo view azimuths: \"stepped\" (paper, Implementation: fixed increments) or \"random\" (U(-180, 180))",
       [](JobConfig& c, const Value& v) {
         auto* str = std::get_if<std::string>(&v);
         if (!str) Fail("expects a string");
         c.refine.sampler.azimuth = refine::ParseAzimuthSampling(*str);
       },
       [](const JobConfig& c) { return Value(refine::ToString(c.refine.sampler.azimuth)); }},
      MakeSampler("refine.target_grid", "pseudo view targets on {-g, 0, g}^2 in NDC (paper: 0.25)",
                  &S::target_grid),
      MakeSampler("refine.zoom_min", "pseudo view zoom, lower (paper: 4)", &S::zoom_min),
      MakeSampler("refine.zoom_max", "pseudo view zoom, upper (paper: 6)", &S::zoom_max),
      MakeSampler("refine.elevation_min_deg", "pseudo view elevation, lower (paper: 5)", &S::elevation_min_deg),
      MakeSampler("refine.elevation_max_deg", "pseudo view elevation, upper (paper: 86)", &S::elevation_max_deg),
      MakeSamplerInt("refine.image_size", "pseudo view size, pixels (paper: 1024)", &S::image_size),
      MakeSampler("refine.sun_min_elevation_deg", "lowest sun of a pseudo view, deg (paper: 45)",
                  &S::sun_min_elevation_deg),
      MakeSampler("refine.sun_window_years", "years of the sun's time window around the acquisitions (paper: 10)",
                  &S::sun_window_years),
      Make("export.dsm_gsd_m", "DSM grid spacing, metres (DFC2019: 0.5)", &JobConfig::exports,
           &ExportConfig::dsm_gsd_m),
      MakeBool("export.ply", "write the model as PLY for splat viewers", &JobConfig::exports, &ExportConfig::ply),
      MakeBool("export.renders", "write PNG renders of the training views", &JobConfig::exports,
               &ExportConfig::renders),
      MakeBool("export.fill_holes",
               "fill the model DSM's holes (alpha <= 0.5) from the measured neighbours, flagged in dsm_mask.tif",
               &JobConfig::exports, &ExportConfig::fill_holes),
      {"job.stages", "the tile job's stages in order, comma-separated registered names (jobs/stages/registry.h)",
       [](JobConfig& c, const Value& v) {
         auto* str = std::get_if<std::string>(&v);
         if (!str) Fail("expects a string");
         c.job.stages = *str;
       },
       [](const JobConfig& c) { return Value(c.job.stages); }},
      {"job.seed", "random seed of the whole job",
       [](JobConfig& c, const Value& v) {
         auto* i = std::get_if<std::int64_t>(&v);
         if (!i || *i < 0) Fail("expects a non-negative integer");
         c.job.seed = std::uint64_t(*i);
       },
       [](const JobConfig& c) { return Value(std::int64_t(c.job.seed)); }},
      MakeInt("job.checkpoint_every", "iterations between checkpoints", &JobConfig::job,
              &JobSettings::checkpoint_every),
      MakeInt("job.log_every", "iterations between log lines", &JobConfig::job, &JobSettings::log_every),
      MakeString("compute.backend",
                 "where the renders run: auto (a CUDA device when built, visible and passing the parity probe; "
                 "else the CPU), cpu, or cuda",
                 &JobConfig::compute, &ComputeConfig::backend),
      Make("compute.gpu_memory_gb",
           "device memory a tile may plan for, GiB (0: the device's free memory); a tile that does not fit fails "
           "at the start of its optimise stage",
           &JobConfig::compute, &ComputeConfig::gpu_memory_gb),
      MakeInt("job.max_alloc_mib",
              "MiB one input-sized allocation (raster window, DSM grid) may take; larger is refused",
              &JobConfig::job, &JobSettings::max_alloc_mib),
  };
  return fields;
}

const Field& FindField(const std::string& key) {
  for (const auto& f : Fields()) {
    if (f.key == key) return f;
  }
  Fail("unknown configuration key '{}' (see `satsplat reconstruct --help-config`)", key);
}

Value FromToml(const toml::node& node, const std::string& key) {
  if (auto b = node.as_boolean()) return b->get();
  if (auto i = node.as_integer()) return std::int64_t(i->get());
  if (auto d = node.as_floating_point()) return d->get();
  if (auto s = node.as_string()) return std::string(s->get());
  Fail("configuration key '{}' must be a boolean, number or string", key);
}

// Sets the key and checks its own range (util/options.h); checks that join several keys wait for Check(), since
// a later key may still change.
void Apply(JobConfig& c, const std::string& key, const Value& v) {
  const Field& f = FindField(key);
  JobConfig next = c;  // a refused value leaves c as it was
  try {
    f.set(next, v);
  } catch (const Error& e) {
    Fail("configuration key '{}' {}", key, e.what());
  }
  try {
    next.Check();
  } catch (const OptionError& e) {
    if (!e.joint() && e.key() == key) throw;
  }
  c = std::move(next);
}

void Walk(JobConfig& c, const toml::table& t, const std::string& prefix) {
  for (const auto& [k, node] : t) {
    const std::string key = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const toml::table* sub = node.as_table()) {
      Walk(c, *sub, key);
    } else {
      Apply(c, key, FromToml(node, key));
    }
  }
}

std::string Format(const Value& v) {
  if (auto* b = std::get_if<bool>(&v)) return *b ? "true" : "false";
  if (auto* i = std::get_if<std::int64_t>(&v)) return std::to_string(*i);
  if (auto* d = std::get_if<double>(&v)) {
    std::string s = fmt::format("{}", *d);
    if (s.find_first_of(".eE") == std::string::npos && s.find("inf") == std::string::npos) s += ".0";
    return s;
  }
  std::ostringstream ss;
  ss << toml::value<std::string>(std::get<std::string>(v));  // quoted and escaped
  return ss.str();
}

}  // namespace

void JobConfig::LoadToml(const std::filesystem::path& path) {
  const std::string text = ReadTextFile(path);
  toml::table t;
  try {
    t = toml::parse(text, path.string());
  } catch (const toml::parse_error& e) {
    FailFile(path.string(), "invalid TOML at line {}: {}", e.source().begin.line, e.description());
  }
  try {
    Walk(*this, t, "");
  } catch (const Error& e) {
    FailFile(path.string(), "{}", e.what());
  }
  // A relative path in a file is relative to the file (a path set before this call is absolute already).
  if (!initialise.dsm.empty() && std::filesystem::path(initialise.dsm).is_relative()) {
    initialise.dsm = (std::filesystem::absolute(path).parent_path() / initialise.dsm).lexically_normal().string();
  }
}

void JobConfig::Set(const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) Fail("--set expects key=value, got '{}'", assignment);
  const std::string key = assignment.substr(0, eq);
  std::string value = assignment.substr(eq + 1);
  FindField(key);  // unknown keys first, with the clearer message
  toml::table t;
  try {
    t = toml::parse("v = " + value);
  } catch (const toml::parse_error&) {
    // A bare word (a path) is taken as a string.
    t = toml::table{{"v", value}};
  }
  Apply(*this, key, FromToml(*t.get("v"), key));
  // On the command line a relative path is relative to the working directory; kept absolute, so that job.toml
  // and resumes from another directory (a batch job's) name the same file.
  if (key == "initialise.dsm" && !initialise.dsm.empty()) initialise.dsm = AbsolutePath(initialise.dsm);
}

std::string AbsolutePath(const std::string& path) {
  return std::filesystem::absolute(path).lexically_normal().string();
}

void InitialiseConfig::Check() const {
  SATSPLAT_CHECK_OPTION(method == "auto" || method == "stereo" || method == "dsm", method,
                        "must be auto, stereo or dsm");
  SATSPLAT_CHECK_OPTION_RANGE(samples_per_flat_cell, 0.01, 16.0);
  SATSPLAT_CHECK_OPTION_RANGE(max_samples_per_cell, 1, 64);
  SATSPLAT_CHECK_OPTION_RANGE(scale_per_spacing, 0.05, 4.0);
  SATSPLAT_CHECK_OPTION_RANGE(ground_window_m, 1.0, 1000.0);
  SATSPLAT_CHECK_OPTION_RANGE(ground_candidate_opacity, 0.01, 0.99);
  SATSPLAT_CHECK_OPTION_RANGE(ground_candidate_min_slope_deg, 0.0, 89.0);
  SATSPLAT_CHECK_OPTION_RANGE(ground_upper_opacity, 0.01, 0.99);
}

void StereoConfig::Check() const {
  SATSPLAT_CHECK_OPTION_RANGE(max_pairs, 1, 255);  // the count layer is a byte
  SATSPLAT_CHECK_OPTION_RANGE(gsd_m, 0.05, 10.0);
  SATSPLAT_CHECK_OPTION_RANGE(margin_m, 0.0, 1000.0);
  SATSPLAT_CHECK_OPTION_RANGE(min_intersection_deg, 0.5, 60.0);
  SATSPLAT_CHECK_OPTION_RANGE(max_intersection_deg, 0.5, 90.0);
  SATSPLAT_CHECK_OPTION_RANGE(bias_cauchy_px, 0.0, 100.0);
  SATSPLAT_CHECK_OPTION(max_intersection_deg > min_intersection_deg, max_intersection_deg,
                        "must exceed stereo.min_intersection_deg");
  if (heights_lo_m != 0 || heights_hi_m != 0) {
    SATSPLAT_CHECK_OPTION_RANGE(heights_lo_m, geo::kMinPlausibleHeightM, geo::kMaxPlausibleHeightM);
    SATSPLAT_CHECK_OPTION_RANGE(heights_hi_m, geo::kMinPlausibleHeightM, geo::kMaxPlausibleHeightM);
    SATSPLAT_CHECK_OPTION(heights_hi_m > heights_lo_m, heights_hi_m, "must exceed stereo.heights_lo_m");
  }
}

void DepthConfig::Check() const {
  SATSPLAT_CHECK_OPTION_RANGE(request_timeout_s, 1.0, worker::kMaxRequestTimeoutSeconds);
}

void ExportConfig::Check() const { SATSPLAT_CHECK_OPTION_RANGE(dsm_gsd_m, 0.01, 100.0); }

void ComputeConfig::Check() const {
  try {
    (void)compute::ParseBackendChoice(backend);
  } catch (const Error& e) {
    throw OptionError("backend", e.what());
  }
  SATSPLAT_CHECK_OPTION_RANGE(gpu_memory_gb, 0.0, kMaxGpuMemoryGb);
}

void JobSettings::Check() const {
  SATSPLAT_CHECK_OPTION_GE(checkpoint_every, 1);
  SATSPLAT_CHECK_OPTION_GE(log_every, 1);
  SATSPLAT_CHECK_OPTION_GE(max_alloc_mib, 1);
  const std::vector<std::string> pipeline = Pipeline();
  for (std::size_t i = 0; i < pipeline.size(); ++i) {
    if (!IsRegisteredStage(pipeline[i])) {
      std::string known;
      for (const auto& s : RegisteredStages()) known += (known.empty() ? "" : ", ") + s.name;
      throw OptionError("stages", fmt::format("names an unknown stage '{}' (known: {})", pipeline[i], known));
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (pipeline[j] == pipeline[i]) {
        throw OptionError("stages", fmt::format("names the stage '{}' twice", pipeline[i]));
      }
    }
  }
  const std::size_t views = pipeline.front() == "stereo" ? 1 : 0;
  SATSPLAT_CHECK_OPTION(pipeline.size() > views && pipeline[views] == "views", stages,
                        "must start with the views stage (after the stereo stage when it runs)");
  SATSPLAT_CHECK_OPTION(
      std::find(pipeline.begin() + std::ptrdiff_t(views), pipeline.end(), "stereo") == pipeline.end(), stages,
      "may name the stereo stage only first");
  SATSPLAT_CHECK_OPTION(pipeline.back() == "export", stages, "must end with the export stage");
}

void JobConfig::Check() const {
  SATSPLAT_CHECK_NESTED(initialise);
  SATSPLAT_CHECK_NESTED(stereo);
  SATSPLAT_CHECK_NESTED(optimise);
  SATSPLAT_CHECK_NESTED(refine);
  SATSPLAT_CHECK_NESTED(depth);
  CheckNestedOptions("export", [&] { exports.Check(); });  // `export` is a C++ keyword
  SATSPLAT_CHECK_NESTED(compute);
  SATSPLAT_CHECK_NESTED(job);
  if (initialise.method == "dsm") {
    SATSPLAT_CHECK_OPTIONS_AGREE(!initialise.dsm.empty(), initialise.dsm,
                                 "must name the initial DSM when initialise.method = dsm (--init-dsm DSM.tif)");
  }
  if (initialise.UsesStereo()) {
    const auto pipeline = job.Pipeline();
    SATSPLAT_CHECK_OPTIONS_AGREE(
        pipeline.front() == "stereo", job.stages,
        fmt::format("must start with the stereo stage: the initial DSM comes from stereo "
                    "(initialise.method = {}{})",
                    initialise.method, initialise.method == "auto" ? " and no initialise.dsm" : ""));
  }
  // Checkpoints fall on densification steps, so that a resumed run is bit-identical to an uninterrupted one.
  SATSPLAT_CHECK_OPTIONS_AGREE(job.checkpoint_every % optimise.densification.every == 0, job.checkpoint_every,
                               fmt::format("must be a multiple of optimise.densification.every ({}) so that "
                                           "resumes are exact",
                                           optimise.densification.every));
}

JobConfig LoadJobConfig(const std::filesystem::path& toml, const std::vector<std::string>& sets) {
  JobConfig c;
  if (!toml.empty()) c.LoadToml(toml);
  for (const auto& s : sets) c.Set(s);
  c.Check();
  return c;
}

std::vector<std::string> JobSettings::Pipeline() const {
  std::vector<std::string> names;
  std::size_t pos = 0;
  while (pos <= stages.size()) {
    const std::size_t comma = std::min(stages.find(',', pos), stages.size());
    std::string name = stages.substr(pos, comma - pos);
    name.erase(0, name.find_first_not_of(" \t"));
    name.erase(name.find_last_not_of(" \t") + 1);
    names.push_back(name);
    pos = comma + 1;
  }
  return names;
}

std::vector<std::pair<std::string, std::string>> JobConfig::Values() const {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& f : Fields()) out.emplace_back(f.key, Format(f.get(*this)));
  return out;
}

namespace {

// Keys that change where a job runs, not what it computes.
bool PlacementKey(const std::string& key) { return key.rfind("compute.", 0) == 0; }

}  // namespace

std::string JobConfig::ToToml() const { return TomlOf(/*with_placement=*/true); }

bool SameJobConfiguration(const std::filesystem::path& path, const JobConfig& config) {
  try {
    JobConfig stored;
    stored.LoadToml(path);
    return stored.ResultToml() == config.ResultToml();
  } catch (const Error&) {
    return false;
  }
}
std::string JobConfig::ResultToml() const { return TomlOf(/*with_placement=*/false); }

std::string JobConfig::TomlOf(bool with_placement) const {
  // Group by the first path component as a TOML table; the rest stays a dotted key.
  std::map<std::string, std::vector<std::pair<std::string, std::string>>> tables;
  for (const auto& [key, value] : Values()) {
    if (!with_placement && PlacementKey(key)) continue;
    const auto dot = key.find('.');
    tables[key.substr(0, dot)].emplace_back(key.substr(dot + 1), value);
  }
  std::string out = "# satsplat tile job configuration (effective values)\n";
  for (const auto& [table, entries] : tables) {
    out += "\n[" + table + "]\n";
    for (const auto& [k, v] : entries) out += k + " = " + v + "\n";
  }
  return out;
}

std::vector<std::pair<std::string, std::string>> JobConfig::Keys() {
  const JobConfig defaults;
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& f : Fields()) out.emplace_back(f.key, Format(f.get(defaults)) + "  " + f.doc);
  return out;
}

}  // namespace satsplat::jobs
