// The satsplat executable: one binary, one sub-command per stage of the workflow (docs/architecture.md,
// "Modules and layering"). Errors print one line naming the file and the problem and exit with status 1; a job
// stopped by SIGTERM or SIGINT after saving its state exits with satsplat::kExitInterrupted (75).

#include <fmt/ranges.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "commands/commands.h"
#include "util/error.h"
#include "util/interrupt.h"
#include "util/logging.h"
#include "util/memory.h"

int main(int argc, char** argv) {
  satsplat::KeepFreedMemoryForReuse();  // per-step buffers reuse the heap (src/util/memory.h)
  CLI::App app{"satsplat: city-scale 3D reconstruction from multi-date satellite images (SatSplatDiff)"};
  app.require_subcommand(1);
  app.footer(fmt::format(
      "Exit status: 0 success; 1 an error (one line naming the file and the problem); {} interrupted by SIGTERM "
      "or SIGINT after saving a checkpoint (reconstruct, run, demo: rerun the same command, `run --resume`, to "
      "continue); other values are CLI11's for a bad command line.",
      satsplat::kExitInterrupted));
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "debug, info, warn or error")->default_val("info");
  app.set_version_flag("--version", "satsplat 0.1.0");
  app.parse_complete_callback([&] { satsplat::SetupLogging(satsplat::ParseLogLevel(log_level)); });

  satsplat::cli::RegisterDatasetCommand(app);
  satsplat::cli::RegisterSynthCommand(app);
  satsplat::cli::RegisterEvalCommand(app);
  satsplat::cli::RegisterReconstructCommand(app);
  satsplat::cli::RegisterDemoCommand(app);
  satsplat::cli::RegisterStereoCommand(app);
  satsplat::cli::RegisterPlanCommand(app);
  satsplat::cli::RegisterRunCommand(app);
  satsplat::cli::RegisterMosaicCommand(app);
  satsplat::cli::RegisterBenchCommand(app);
  satsplat::cli::RegisterWorkerCommand(app);
  satsplat::cli::RegisterRenderCommand(app);
  satsplat::cli::RegisterReportCommand(app);
  satsplat::cli::RegisterDepthCommand(app);
  // The command word, checked before CLI11 parses: with --help anywhere CLI11 would print the main help and exit 0
  // for a misspelt command (`satsplat nosuchcommand --help`).
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--log-level") {
      ++i;  // its value
      continue;
    }
    if (!arg.empty() && arg[0] == '-') continue;
    std::vector<std::string> names;
    for (const CLI::App* c : app.get_subcommands([](const CLI::App*) { return true; })) {
      names.push_back(c->get_name());
    }
    if (std::find(names.begin(), names.end(), arg) == names.end()) {
      std::fprintf(stderr, "satsplat: error: unknown command '%s' (commands: %s; see satsplat --help)\n",
                   arg.c_str(), fmt::format("{}", fmt::join(names, ", ")).c_str());
      return 1;
    }
    break;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const satsplat::Interrupted& e) {
    std::fprintf(stderr, "satsplat: interrupted: %s\n", e.what());
    return satsplat::kExitInterrupted;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "satsplat: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
