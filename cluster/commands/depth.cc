// satsplat depth DATASET --worker "CMD" [--model DIR] [--out DIR] [--gpu N] [--log FILE]: the monocular depth
// maps of a dataset's images from a worker's `depth` op (docs/formats.md, "Depth maps from a worker"), written
// as <out>/<image>.tif (default out: DATASET/depth, where the dataset reader finds them for the optimise stage's
// depth prior). Disparity (Depth Anything V2) is turned into satsplat's depth (larger = further).

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "commands/commands.h"
#include "commands/worker_options.h"
#include "io/dataset.h"
#include "util/error.h"
#include "util/timer.h"
#include "worker/client.h"
#include "worker/depth_maps.h"
#include "worker/process.h"

namespace satsplat::cli {
namespace fs = std::filesystem;

namespace {

struct DepthArgs {
  std::string dataset, worker, model, out, log;
  int gpu = -1;
  double request_timeout_s = worker::kDefaultRequestTimeoutSeconds;
};

void RunDepth(const DepthArgs& a) {
  const io::Dataset dataset = io::ReadDataset(a.dataset);
  worker::WorkerClient client(CommandWorkerOptions(a.worker, "depth: --worker", a.model, a.log,
                                                   a.request_timeout_s, worker::Op::kDepth, a.gpu));
  client.Start();  // before any image: a worker that cannot start or cannot 'depth' fails here
  const fs::path out = a.out.empty() ? dataset.root / "depth" : fs::path(a.out);
  Timer timer;
  const worker::DepthMapsResult r = worker::WriteDepthMaps(dataset, client, out);
  client.Shutdown();
  spdlog::info("depth: {} map(s) in {} ({:.1f} s, {:.1f} s of it in the worker)", r.written.size(), out.string(),
               timer.Seconds(), r.worker_seconds);
}

}  // namespace

void RegisterDepthCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand(
      "depth",
      "Monocular depth maps of a dataset's images from a model worker's 'depth' op (e.g. python -m "
      "satsplat_worker --backend depth-anything-v2), written as OUT/<image>.tif in satsplat's convention "
      "(larger = further; a worker's disparity d becomes max(d) - d), the maps the optimise stage's depth prior "
      "reads");
  auto a = std::make_shared<DepthArgs>();
  cmd->add_option("DATASET", a->dataset, "Dataset folder (DFC2019, Sat-NeRF or GeoTIFF+RPC)")->required();
  cmd->add_option("--worker", a->worker,
                  "The worker's command line, e.g. \"python -m satsplat_worker --backend depth-anything-v2\"")
      ->required();
  cmd->add_option("--model", a->model, "The worker's model folder (passed as --model DIR; must exist)");
  cmd->add_option("--out", a->out, "Output folder (default: DATASET/depth, where the dataset reader looks)");
  cmd->add_option("--gpu", a->gpu, "GPU for the worker (its CUDA_VISIBLE_DEVICES; -1: none set)")->default_val(-1);
  cmd->add_option("--log", a->log, "Append the worker's stderr to this file (default: satsplat's stderr)");
  cmd->add_option("--request-timeout", a->request_timeout_s, "Seconds one image may take in the worker")
      ->default_val(worker::kDefaultRequestTimeoutSeconds)
      ->check(CLI::PositiveNumber);
  cmd->callback([a] { RunDepth(*a); });
}

}  // namespace satsplat::cli
