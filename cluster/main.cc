// The satsplat executable: one binary, one sub-command per stage of the workflow (docs/architecture.md,
// "Modules and layering"). Errors print one line naming the file and the problem and exit with status 1.

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>

#include "commands/commands.h"
#include "util/error.h"
#include "util/logging.h"
#include "util/memory.h"

int main(int argc, char** argv) {
  satsplat::KeepFreedMemoryForReuse();  // per-step buffers reuse the heap (src/util/memory.h)
  CLI::App app{"satsplat: city-scale 3D reconstruction from multi-date satellite images (SatSplatDiff)"};
  app.require_subcommand(1);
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
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "satsplat: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
