// satsplat run plan.json --out OUT [--config job.toml] [--set key=value ...] [--resume] [--blend-band M]
// satsplat mosaic OUT [--blend-band M]

#include "cluster/run/run.h"

#include <fmt/format.h>
#include <mpi.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <iostream>
#include <memory>

#include "cluster/run/gpu_binding.h"
#include "commands/commands.h"
#include "mosaic/mosaic.h"
#include "util/error.h"
#include "util/interrupt.h"

namespace satsplat::cli {
namespace fs = std::filesystem;

namespace {

// MPI for the lifetime of the command: initialised on entry (funneled: only the main thread calls MPI; rank 0's
// own worker thread does not), finalised on every way out.
class MpiSession {
 public:
  MpiSession() {
    int provided = 0;
    MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
    if (provided < MPI_THREAD_FUNNELED) spdlog::warn("run: the MPI library gives no thread support");
    MPI_Comm_rank(MPI_COMM_WORLD, &rank_);
    MPI_Comm_size(MPI_COMM_WORLD, &size_);
  }
  ~MpiSession() { MPI_Finalize(); }
  int rank() const { return rank_; }
  int size() const { return size_; }

 private:
  int rank_ = 0, size_ = 1;
};

}  // namespace

void RegisterRunCommand(CLI::App& app) {
  CLI::App* cmd =
      app.add_subcommand("run", "Run the tiles of a plan (under mpirun or srun, or alone) and mosaic them");
  struct Args {
    std::string plan, out, config;
    std::vector<std::string> sets;
    bool resume = false, no_mosaic = false;
    double blend_band_m = mosaic::kDefaultBlendBandM;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("PLAN", a->plan, "Plan file from `satsplat plan`")->required();
  cmd->add_option("--out", a->out, "Run folder")->required();
  cmd->add_option("--config", a->config, "Job configuration (TOML), shared by every tile");
  cmd->add_option("--set", a->sets, "Override one configuration key, e.g. initialise.dsm=DSM.tif")->take_all();
  cmd->add_flag("--resume", a->resume, "Continue the run in OUT: skip tiles whose outputs are complete and valid");
  cmd->add_option("--blend-band", a->blend_band_m, "Width of the DSM blend band across tile bisectors, metres")
      ->default_val(mosaic::kDefaultBlendBandM);
  cmd->add_flag("--no-mosaic", a->no_mosaic, "Leave the mosaic for a later `satsplat mosaic OUT`");
  cmd->callback([a] {
    int exit_code = 0;
    std::string error;
    bool interrupted = false;
    {
      MpiSession mpi;
      try {
        cluster::RunOptions o;
        o.plan = a->plan;
        o.out = a->out;
        o.resume = a->resume;
        o.blend_band_m = a->blend_band_m;
        o.config = jobs::LoadJobConfig(a->config, a->sets);
        InstallInterruptHandlers();  // SIGTERM / SIGINT: tiles checkpoint and stop, exit kExitInterrupted
        const cluster::GpuBinding gpu = cluster::BindGpu(MPI_COMM_WORLD);
        spdlog::info("rank {} of {}: {}", mpi.rank(), mpi.size(), gpu.Describe());
        o.gpu_device = gpu.device;
        const cluster::RunSummary s = cluster::RunPlan(o, MPI_COMM_WORLD);
        if (mpi.rank() == 0) {
          std::cout << fmt::format(
              "run: {} tiles: {} done ({} reused from an earlier run), {} failed, {} interrupted, {} skipped; "
              "status {}\n",
              s.tiles, s.done + s.reused, s.reused, s.failed, s.interrupted, s.skipped,
              (o.out / "status.json").string());
        }
        if (s.interrupted > 0 || s.pending > 0) {
          interrupted = true;
          Fail(
              "{}: run stopped by a signal ({} tile(s) interrupted with their checkpoints, {} not started); "
              "`run --resume` continues it",
              o.out.string(), s.interrupted, s.pending);
        }
        if (mpi.rank() == 0) {
          if (!a->no_mosaic && s.done + s.reused > 0) {
            cluster::MosaicRun(o.out, o.blend_band_m);
            std::cout << "run: mosaic in " << (o.out / "mosaic").string() << "\n";
          }
          if (s.done + s.reused == 0 && s.failed == 0 && s.skipped > 0) {
            Fail("no tile could run: all {} tiles are flagged by the plan {} (see their flags there and in {})",
                 s.skipped, o.plan.string(), (o.out / "status.json").string());
          }
          if (s.failed > 0) {
            Fail("{} of {} tiles failed; {} lists them with their errors", s.failed, s.tiles,
                 (o.out / "status.json").string());
          }
        }
      } catch (const std::exception& e) {
        error = e.what();
        exit_code = 1;
      }
      if (exit_code != 0 && mpi.rank() != 0) {
        // Rank 0 reports; the others leave quietly with the same status.
        spdlog::debug("rank {}: {}", mpi.rank(), error);
        error.clear();
      }
    }
    if (interrupted) {
      if (!error.empty()) throw Interrupted(error);
      std::exit(kExitInterrupted);
    }
    if (!error.empty()) throw Error(error);
    if (exit_code != 0) std::exit(exit_code);
  });
}

void RegisterMosaicCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("mosaic", "Mosaic the DSMs and Gaussians of a run folder's complete tiles");
  struct Args {
    std::string out;
    double blend_band_m = mosaic::kDefaultBlendBandM;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("OUT", a->out, "Run folder of `satsplat run`")->required();
  cmd->add_option("--blend-band", a->blend_band_m, "Width of the DSM blend band across tile bisectors, metres")
      ->default_val(mosaic::kDefaultBlendBandM);
  cmd->callback([a] {
    const int n = cluster::MosaicRun(a->out, a->blend_band_m);
    std::cout << "mosaic: " << n << " tiles -> " << (fs::path(a->out) / "mosaic").string() << "\n";
  });
}

}  // namespace satsplat::cli
