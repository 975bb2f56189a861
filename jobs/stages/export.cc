// The export stage: the latest model's DSM (jobs/model_dsm.h), the model as HDF5 and PLY, renders of the
// training views beside the images they were trained on, and metrics.json (the stages' summaries, the DSM scores
// against the truth where the dataset has one), written last.

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "eval/dsm_eval.h"
#include "eval/image_eval.h"
#include "io/model_store.h"
#include "io/quicklook.h"
#include "jobs/model_dsm.h"
#include "jobs/stages/registry.h"
#include "optim/trainer.h"
#include "render/view_output.h"
#include "render/view_render.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// The pixels of a view that see the tile (its mask, all of them without one) as a grey PNG: 255 in, 0 out; the
// mask folder of `eval images --mask`.
void WriteMaskPng(const fs::path& path, const optim::TrainingView& v) {
  splat::Image<float> mask(3, v.camera.height, v.camera.width);
  for (int ch = 0; ch < 3; ++ch)
    for (int row = 0; row < v.camera.height; ++row)
      for (int col = 0; col < v.camera.width; ++col)
        mask.at(ch, row, col) = v.mask.empty() ? 1.0f : v.mask.at(0, row, col);
  render::WriteViewPng(path, mask);
}

// The held-out views (test.txt; docs/eval.md "Held-out views"): their radiometry is unknown to the model, so each
// renders with the mean of the training images' C, c and L_a, its own camera and sun; the scores are those of
// `eval images` on the PNGs (PSNR, the histogram-matched PSNR the paper reports, SSIM, CW-SSIM) over the pixels
// that see the tile. Null when there are none.
json ScoreHeldOutViews(const JobContext& ctx, const optim::SceneModel& model) {
  if (ctx.heldout.empty()) return nullptr;
  const JobConfig& cfg = ctx.options.config;
  render::ViewLighting lighting;
  SATSPLAT_CHECK(!model.radiometry.empty(), "the model has no training images' radiometry");
  lighting.radiometry = model.radiometry.front();
  lighting.radiometry.gain.setZero(), lighting.radiometry.bias.setZero(), lighting.radiometry.ambient.setZero();
  for (const auto& r : model.radiometry) {
    lighting.radiometry.gain += r.gain, lighting.radiometry.bias += r.bias,
        lighting.radiometry.ambient += r.ambient;
  }
  const double n = double(model.radiometry.size());
  lighting.radiometry.gain /= n, lighting.radiometry.bias /= n, lighting.radiometry.ambient /= n;
  render::RenderSettings settings;
  settings.formation = optim::ImageFormationOptionsOf(cfg.optimise);
  settings.sun_margin_factor = cfg.optimise.sun_margin_factor;
  const fs::path renders = ctx.Out("heldout/renders"), views = ctx.Out("heldout/views"),
                 masks = ctx.Out("heldout/masks");
  for (const fs::path& d : {renders, views, masks}) fs::create_directories(d);
  for (const optim::TrainingView& v : ctx.heldout) {
    if (cfg.optimise.shadows) lighting.sun_dir_in_tile = v.sun_dir_in_tile;
    const render::RenderedModelView r = render::RenderModelView(model.surfels, v.camera, lighting, settings);
    render::WriteViewPng(renders / (v.name + ".png"), r.rgb);
    render::WriteViewPng(views / (v.name + ".png"), v.target);
    WriteMaskPng(masks / (v.name + ".png"), v);
  }
  json j = eval::ToJson(eval::EvaluateImageFolders(eval::FolderPair(renders, views, masks)));
  j["radiometry"] = "mean of the training images' C, c, L_a";
  j["scored"] = "pixels that see the tile (heldout/masks)";
  return j;
}

class ExportStage : public Stage {
 public:
  std::string name() const override { return "export"; }
  StageIo io(const JobContext& ctx) const override {
    StageIo io;
    io.reads_model = true;
    io.outputs = {"dsm.tif", "dsm_mask.tif", "model.h5"};
    if (ctx.config().exports.ply) io.outputs.push_back("model.ply");
    if (ctx.config().exports.renders) {
      for (const auto& v : ctx.views) {
        io.outputs.push_back("renders/" + v.name + ".png");
        io.outputs.push_back("views/" + v.name + ".png");
        io.outputs.push_back("masks/" + v.name + ".png");
      }
    }
    for (const auto& v : ctx.heldout) {
      for (const char* dir : {"heldout/renders/", "heldout/views/", "heldout/masks/"})
        io.outputs.push_back(dir + v.name + ".png");
    }
    io.outputs.push_back("metrics.json");  // last: the job is complete when it exists
    return io;
  }
  // The renders use the image formation's options; the scores use the init DSM.
  std::vector<std::string> option_keys() const override {
    return {"export.", "optimise.", "initialise.dsm", "initialise.method"};
  }
  StageStatus Run(JobContext& ctx) override {
    const JobConfig& cfg = ctx.options.config;
    const io::StoredModel stored = io::ReadModelHdf5(ctx.LatestModel().model);
    const optim::SceneModel model = FromStored(stored);
    const ModelDsmStats dsm = WriteModelDsm(ctx, model, ctx.Out("dsm.tif"));
    io::WriteModelHdf5(ctx.Out("model.h5"), stored);
    if (cfg.exports.ply) io::WriteModelPly(ctx.Out("model.ply"), stored);
    if (cfg.exports.renders) {
      fs::create_directories(ctx.Out("renders"));
      fs::create_directories(ctx.Out("views"));
      fs::create_directories(ctx.Out("masks"));
      optim::Trainer view_renderer(ctx.views, model, cfg.optimise, ctx.HalfExtent(), ctx.source_gsd_m);
      for (int i = 0; i < int(ctx.views.size()); ++i) {
        const optim::TrainingView& v = ctx.views[std::size_t(i)];
        render::WriteViewPng(ctx.Out("renders/" + v.name + ".png"), view_renderer.RenderView(i));
        // The image the job trained on (its window over the tile), the render's reference (the report).
        render::WriteViewPng(ctx.Out("views/" + v.name + ".png"), v.target);
        WriteMaskPng(ctx.Out("masks/" + v.name + ".png"), v);  // the pixels the losses and the report score
      }
    }
    const json heldout = ScoreHeldOutViews(ctx, model);
    // The stages' summaries in pipeline order: a later stage's key replaces an earlier one's.
    json metrics = json::object();
    for (const auto& path : ctx.summaries) metrics.update(json::parse(ReadTextFile(path)));
    metrics["surfels"] = stored.surfels.size();
    metrics["format"] = "satsplat-metrics";
    metrics["version"] = 1;
    metrics["dsm"] = ctx.Out("dsm.tif").string();
    metrics["dsm_mask"] = ModelDsmMaskPath(ctx.Out("dsm.tif")).string();
    // The share of the DSM the model measured (alpha > 0.5), and what became of the rest.
    metrics["dsm_measured_fraction"] = dsm.measured_fraction();
    metrics["dsm_filled_cells"] = dsm.filled;
    metrics["dsm_fill"] = cfg.exports.fill_holes ? std::string(kDsmFillMethod) : std::string("none (holes left)");
    metrics["model_h5"] = ctx.Out("model.h5").string();
    metrics["images"] = ctx.views.size();
    if (!heldout.is_null()) metrics["heldout"] = heldout;
    // What the DSMs were scored against and the initial DSM, for the report (report/report.h).
    if (!ctx.init_dsm.empty()) metrics["init_dsm"] = ctx.init_dsm.string();
    if (ctx.dataset.truth_dsm) {
      metrics["truth"] = {{"dsm", ctx.dataset.truth_dsm->string()},
                          {"dsm_txt", ctx.dataset.truth_dsm_txt ? ctx.dataset.truth_dsm_txt->string() : ""},
                          {"cls", ctx.dataset.truth_cls ? ctx.dataset.truth_cls->string() : ""}};
    }
    {
      int with_depth = 0;
      for (const auto& v : ctx.views) with_depth += v.mono_depth.empty() ? 0 : 1;
      const auto& o = ctx.options.config.optimise;
      metrics["depth_prior"] = !o.depth_prior ? std::string("switched off (optimise.depth_prior = false)")
                               : with_depth == 0
                                   ? std::string("no depth maps given: inactive")
                                   : fmt::format("{} of {} views with depth maps, first {} iterations", with_depth,
                                                 ctx.views.size(), o.depth_prior_iterations);
    }
    if (ctx.dataset.truth_dsm && !ctx.init_dsm.empty()) {
      eval::DsmEvalInputs in;
      in.gt = *ctx.dataset.truth_dsm;
      in.gt_txt = ctx.dataset.truth_dsm_txt;
      in.cls = ctx.dataset.truth_cls;
      in.pred = ctx.Out("dsm.tif");
      const auto after = eval::EvaluateDsmFiles(in, {});
      in.pred = ctx.init_dsm;
      const auto before = eval::EvaluateDsmFiles(in, {});
      in.pred = ctx.FirstModel().dsm;
      SATSPLAT_CHECK(!in.pred.empty(), "the first model stage ({}) writes a DSM", ctx.FirstModel().stage);
      const auto initial_model = eval::EvaluateDsmFiles(in, {});
      metrics["dsm_eval"] = {{"exported", eval::ToJson(after)},
                             {"initial_dsm", eval::ToJson(before)},
                             {"initial_model", eval::ToJson(initial_model)}};
      // Every MAE with its completeness (the fraction of the truth's pixels within 1 m, eval/dsm_metrics.h)
      // and the fraction of them the DSM scored at all: a DSM with holes cannot hide them.
      const auto put = [&](const std::string& key, const eval::DsmReport& r) {
        const eval::DsmScore& s = r.evaluation.scene;
        metrics[key + "mae_reg_m"] = s.mae_reg_m;
        metrics[key + "completeness"] = s.completeness;
        metrics[key + "scored_fraction"] =
            s.evaluated_pixels > 0 ? double(s.scored_pixels) / double(s.evaluated_pixels) : 0.0;
      };
      put("", after);
      put("init_", before);
      put("initial_model_", initial_model);
      // The stages that record the DSM of the model they read (the refine stage): their before/after scores.
      for (const auto& m : ctx.models) {
        if (m.dsm.empty() || m.dsm_before.empty()) continue;
        in.pred = m.dsm_before;
        const double mae_before = eval::EvaluateDsmFiles(in, {}).evaluation.scene.mae_reg_m;
        in.pred = m.dsm;
        const double mae_after = eval::EvaluateDsmFiles(in, {}).evaluation.scene.mae_reg_m;
        metrics[m.stage + "_mae_reg_before_m"] = mae_before;
        metrics[m.stage + "_mae_reg_after_m"] = mae_after;
      }
    }
    WriteTextAtomically(ctx.Out("metrics.json"), metrics.dump(2) + "\n");
    return StageStatus::kDone;
  }
};

}  // namespace

std::unique_ptr<Stage> MakeExportStage() { return std::make_unique<ExportStage>(); }

}  // namespace satsplat::jobs
