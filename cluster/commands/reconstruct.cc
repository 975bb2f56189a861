// satsplat reconstruct DATASET --out OUT [--config job.toml] [--set key=value ...] [--init-dsm DSM.tif]
//                      [--aoi E0,N0,E1,N1 [--epsg N]] [--restart]
// satsplat demo [--out DIR] [--iterations N]

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands/commands.h"
#include "commands/parse.h"
#include "commands/report.h"
#include "eval/dsm_eval.h"
#include "geo/frame.h"
#include "jobs/tile_job.h"
#include "synth/synth.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/interrupt.h"
#include "util/timer.h"

namespace satsplat::cli {
namespace fs = std::filesystem;

namespace {

// Iterations of `satsplat demo`: the paper's 12,000 take hours on a 2-core CPU; the demo runs a short schedule
// that still shows the DSM improving (docs/benchmarks.md has the full-schedule figures).
constexpr int kDemoIterations = 200;
// The demo's refine stage: the in-tree classical worker on a short schedule (the paper's is 5 cycles of 10,000
// iterations on 180 views of 1024 px; docs/benchmarks.md times this one).
constexpr int kDemoRefineCycles = 1;
constexpr int kDemoRefineViews = 9;  // one per target cell of the stepped sampler
constexpr int kDemoRefineIterations = 60;
constexpr int kDemoRefineImagePx = 128;
constexpr int kDemoRefineDensifyEvery = 30;

// Progress: a rewritten status line on a terminal, plain log lines every `log_every` iterations otherwise.
std::function<void(const optim::StepStats&, int)> ProgressPrinter(int log_every) {
  const bool tty = ::isatty(::fileno(stderr)) != 0;
  auto timer = std::make_shared<Timer>();
  auto first = std::make_shared<int>(-1);
  return [=](const optim::StepStats& s, int total) {
    if (*first < 0) *first = s.iteration, timer->Restart();
    const int done = s.iteration + 1 - *first;
    const double per = timer->Seconds() / std::max(1, done);
    const double eta = per * (total - s.iteration - 1);
    const std::string line = fmt::format(
        "optimise {:>6}/{} loss {:.4f} (img {:.4f} shadow {:.3f} norm {:.3f} dist {:.4f}) psnr {:.2f} dB, "
        "{} surfels, {:.2f} s/it, ETA {:.0f} s",
        s.iteration + 1, total, s.loss_total, s.loss_img, s.loss_shadow, s.loss_norm, s.loss_dist, s.psnr,
        s.surfels, per, eta);
    if (tty) {
      std::fprintf(stderr, "\r%s\033[K", line.c_str());
      if (s.iteration + 1 == total) std::fprintf(stderr, "\n");
    } else if ((s.iteration + 1) % log_every == 0 || s.iteration + 1 == total) {
      spdlog::info("{}", line);
    }
  };
}

}  // namespace

void RegisterReconstructCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("reconstruct",
                                     "Run the tile job (its stages, job.stages: stereo, views, initialise, "
                                     "optimise, refine, export by default) on a dataset");
  struct Args {
    std::string dataset, out, config, init_dsm, aoi;
    int epsg = 0;
    std::vector<std::string> sets;
    bool help_config = false;
    bool restart = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("DATASET", a->dataset, "Dataset folder (DFC2019, Sat-NeRF or GeoTIFF+RPC)");
  cmd->add_option("--out", a->out, "Output folder; a rerun in the same folder resumes");
  cmd->add_option("--config", a->config, "Job configuration (TOML)");
  cmd->add_option("--set", a->sets, "Override one configuration key, e.g. optimise.iterations=1500")->take_all();
  cmd->add_option("--init-dsm", a->init_dsm, "Initial DSM GeoTIFF in UTM (same as --set initialise.dsm=PATH)");
  cmd->add_option(
      "--aoi", a->aoi,
      "The tile E0,N0,E1,N1 in UTM metres (default: the initial DSM's extent, or without one the largest "
      "area on the grid that 2 or more images see at every height)");
  cmd->add_option("--epsg", a->epsg,
                  "UTM zone of --aoi as EPSG code (default: the DSM's, else the images' centre)");
  cmd->add_flag("--help-config", a->help_config, "List every configuration key with its default and exit");
  cmd->add_flag("--restart", a->restart,
                "Discard the job already in --out (its stage records and checkpoints) and run every stage anew");
  cmd->callback([a] {
    if (a->help_config) {
      for (const auto& [k, v] : jobs::JobConfig::Keys()) std::cout << k << " = " << v << "\n";
      return;
    }
    if (a->dataset.empty() || a->out.empty()) Fail("reconstruct needs DATASET and --out");
    jobs::TileJobOptions o;
    o.dataset = a->dataset;
    o.out = a->out;
    o.restart = a->restart;
    o.config = jobs::LoadJobConfig(a->config, a->sets);
    if (!a->init_dsm.empty()) {
      o.config.initialise.dsm = jobs::AbsolutePath(a->init_dsm);
      o.config.Check();  // initialise.method agrees with the DSM
    }
    if (!a->aoi.empty()) {
      const std::vector<double> v = ParseNumbers(a->aoi, 4, "--aoi");
      if (!(v[2] > v[0] && v[3] > v[1])) Fail("--aoi must be E0,N0,E1,N1 with E0 < E1 and N0 < N1");
      o.tile_utm = geo::UtmBox{v[0], v[1], v[2], v[3]};
    }
    if (a->epsg != 0 && !geo::UtmZoneOfEpsg(a->epsg))
      Fail("--epsg {} is not a UTM zone (326zz or 327zz)", a->epsg);
    o.tile_epsg = a->epsg;
    o.on_step = ProgressPrinter(o.config.job.log_every);
    InstallInterruptHandlers();  // SIGTERM / SIGINT: a checkpoint at the next step, exit kExitInterrupted
    const jobs::TileJobResult r = jobs::RunTileJob(o);
    if (r.interrupted) {
      throw Interrupted(
          fmt::format("{}: reconstruct stopped by {} with its state saved; rerun the same command "
                      "to continue",
                      o.out.string(), InterruptSignalName()));
    }
    const auto m = nlohmann::json::parse(ReadTextFile(r.metrics_json));
    std::cout << fmt::format("reconstruct: {} iterations, {} surfels; DSM {}, model {}, metrics {}\n",
                             m.value("iterations", 0), m.value("surfels", 0), r.dsm.string(), r.model_h5.string(),
                             r.metrics_json.string());
    if (m.contains("mae_reg_m")) {
      std::cout << fmt::format("reconstruct: MAE_reg {:.3f} m against the truth (initial DSM {:.3f} m)\n",
                               m["mae_reg_m"].get<double>(), m["init_mae_reg_m"].get<double>());
    }
    if (!r.report.empty()) std::cout << "reconstruct: report " << r.report.string() << "\n";
  });
}

void RegisterDemoCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "demo", "Synthesise the `small` scene, make its DSM by stereo, reconstruct it and score the DSM");
  struct Args {
    std::string out = "satsplat-demo";
    std::string preset = "small";
    int iterations = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--out", a->out, "Folder for the scene and the results")->default_val("satsplat-demo");
  cmd->add_option("--preset", a->preset, "Scene preset")
      ->check(CLI::IsMember({"tiny", "small", "jax-like"}))
      ->default_val("small");
  cmd->add_option("--iterations", a->iterations, "Optimisation iterations (default: the demo schedule)");
  cmd->callback([a] {
    const fs::path out = a->out;
    const fs::path scene = out / "scene";
    Timer timer;
    if (!fs::exists(scene / "synth_truth.json")) {
      synth::SynthOptions so;
      so.preset = a->preset;
      so.seed = 1;
      so.out = scene;
      const auto s = synth::Synthesize(so);
      std::cout << fmt::format("demo: synthesised {} images of {} in {:.1f} s\n", s.images.size(), s.aoi,
                               s.seconds);
    }
    const auto truth = nlohmann::json::parse(ReadTextFile(scene / "synth_truth.json"));
    const std::string aoi = truth["aoi"];
    jobs::TileJobOptions o;
    o.dataset = scene;
    o.out = out / "reconstruction";
    // The whole pipeline from the images: the stereo stage makes the initial DSM over the scene's AOI (and a
    // margin) in the scene's altitude range.
    {
      const double half = truth["aoi_m"].get<double>() / 2;
      const auto& origin = truth["tile_origin_utm"];
      const double e = origin[0], n = origin[1];
      o.tile_utm = geo::UtmBox{e - half, n - half, e + half, n + half};
      o.tile_epsg = truth["utm_epsg"].get<int>();
      o.heights =
          std::make_pair(truth["altitude_range_m"][0].get<double>(), truth["altitude_range_m"][1].get<double>());
    }
    o.config.optimise.iterations = a->iterations > 0 ? a->iterations : kDemoIterations;
    // refine.worker stays "": this satsplat's `worker --backend classical`.
    o.config.refine.cycles = kDemoRefineCycles;
    o.config.refine.pseudo_views = kDemoRefineViews;
    o.config.refine.iterations = kDemoRefineIterations;
    o.config.refine.sampler.image_size = kDemoRefineImagePx;
    o.config.refine.densify_start = o.config.refine.densify_every = kDemoRefineDensifyEvery;
    o.on_step = ProgressPrinter(o.config.job.log_every);
    InstallInterruptHandlers();  // SIGTERM / SIGINT: a checkpoint at the next step, exit kExitInterrupted
    const jobs::TileJobResult r = jobs::RunTileJob(o);
    if (r.interrupted) {
      throw Interrupted(
          fmt::format("{}: demo stopped by {} with its state saved; rerun the same command "
                      "to continue",
                      o.out.string(), InterruptSignalName()));
    }
    const auto m = nlohmann::json::parse(ReadTextFile(r.metrics_json));
    eval::DsmEvalInputs in;
    in.pred = r.dsm;
    in.gt = scene / (aoi + "_DSM.tif");
    in.gt_txt = scene / (aoi + "_DSM.txt");
    in.cls = scene / (aoi + "_CLS.tif");
    const auto looks = eval::WriteDsmQuicklooks(eval::EvaluateDsmFiles(in, {}), o.out / "quicklooks", "dsm");
    {
      eval::DsmEvalInputs synthetic = in;
      synthetic.pred = scene / "init" / (aoi + "_DSM_init.tif");
      std::cout << fmt::format(
          "demo: stereo DSM from the images (stereo stage) MAE_reg {:.3f} m (the scene's synthetic "
          "photogrammetry-like DSM: {:.3f} m)\n",
          m["init_mae_reg_m"].get<double>(), eval::EvaluateDsmFiles(synthetic, {}).evaluation.scene.mae_reg_m);
    }
    std::cout << fmt::format(
        "demo: DSM MAE_reg {:.3f} m (initial stereo DSM {:.3f} m), training-view PSNR {:.2f} -> {:.2f} dB, {} "
        "surfels, "
        "{:.0f} s\n",
        m["mae_reg_m"].get<double>(), m["init_mae_reg_m"].get<double>(), m["psnr_before_db"].get<double>(),
        m["psnr_after_db"].get<double>(), m["surfels"].get<int>(), timer.Seconds());
    if (m.contains("refine_mae_reg_before_m")) {
      std::cout << fmt::format(
          "demo: refine ({} worker, {} cycle(s) of {} views) DSM MAE_reg {:.3f} -> {:.3f} m\n",
          m["refine"]["worker_backend"].get<std::string>(), m["refine"]["cycles"].get<int>(),
          m["refine"]["pseudo_views"].get<int>(), m["refine_mae_reg_before_m"].get<double>(),
          m["refine_mae_reg_after_m"].get<double>());
    }
    {
      // The stages as the runner recorded them (OUT/stages.json, docs/formats.md "Stage records").
      const auto records = nlohmann::json::parse(ReadTextFile(o.out / "stages.json"));
      std::string line;
      for (const auto& rec : records["stages"]) {
        line += fmt::format("{}{} {:.1f} s", line.empty() ? "" : ", ", rec["name"].get<std::string>(),
                            rec["seconds"].get<double>());
      }
      std::cout << "demo: stages " << line << "\n";
    }
    // The report again, now with novel views of the model and of the true scene (the tile job wrote it without).
    const fs::path page = WriteReportWithViews(o.out);
    std::cout << "demo: outputs\n"
              << "  stereo DSM   " << (o.out / "stereo" / "dsm.tif").string() << " (report "
              << (o.out / "stereo" / "report.json").string() << ")\n"
              << "  DSM          " << r.dsm.string() << "\n"
              << "  model        " << r.model_h5.string() << " and " << r.model_ply.string() << "\n"
              << "  renders      " << (o.out / "renders").string() << "\n"
              << "  quicklooks   " << looks.error_png.string() << ", " << looks.dsm_png.string() << "\n"
              << "  metrics      " << r.metrics_json.string() << "\n"
              << "  truth        " << (scene / (aoi + "_DSM.tif")).string() << "\n"
              << "  report       " << page.string() << "\n";
  });
}

}  // namespace satsplat::cli
