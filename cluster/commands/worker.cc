// satsplat worker --backend identity|classical|oracle [--model DIR]: the in-tree model worker (docs/formats.md,
// "The worker protocol"), speaking JSON lines on stdin and stdout; its log goes to stderr.

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>
#include <memory>

#include "commands/commands.h"
#include "synth/oracle_backend.h"
#include "util/error.h"
#include "worker/backends.h"
#include "worker/server.h"

namespace satsplat::cli {
namespace {

// The backends `satsplat worker` offers: the built-in ones and the synthetic scene's oracle (src/synth).
worker::BackendRegistry WorkerBackends() {
  worker::BackendRegistry r = worker::BuiltinBackends();
  synth::AddOracleBackend(&r);
  return r;
}

struct WorkerArgs {
  std::string backend = "classical";
  std::string model;
};

}  // namespace

void RegisterWorkerCommand(CLI::App& app) {
  auto registry = std::make_shared<worker::BackendRegistry>(WorkerBackends());
  CLI::App* cmd = app.add_subcommand(
      "worker",
      "The in-tree model worker: prints its handshake, then answers refine/depth/embed requests (JSON lines on "
      "stdin and stdout, images as files; docs/formats.md, \"The worker protocol\"). Backends: " +
          registry->Describe());
  auto a = std::make_shared<WorkerArgs>();
  cmd->add_option("--backend", a->backend, "The backend")
      ->check(CLI::IsMember(registry->names()))
      ->default_val("classical");
  cmd->add_option("--model", a->model, "Model folder (must exist; the in-tree backends need none)");
  cmd->callback([a, registry] {
    std::error_code ec;
    if (!a->model.empty() && !std::filesystem::is_directory(a->model, ec))
      FailFile(a->model, "the worker's model folder does not exist");
    worker::BackendOptions options;
    options.model_dir = a->model;
    const std::unique_ptr<worker::Backend> backend = registry->Make(a->backend, options);
    const int status = worker::Serve(*backend, std::cin, std::cout);
    if (status != 0) Fail("worker: its output stream failed");
  });
}

}  // namespace satsplat::cli
