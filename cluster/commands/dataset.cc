// satsplat dataset info DIR [--json]

#include <CLI/CLI.hpp>

#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands/commands.h"
#include "io/dataset.h"
#include "io/dataset_report.h"

namespace satsplat::cli {

void RegisterDatasetCommand(CLI::App& app) {
  CLI::App* dataset = app.add_subcommand("dataset", "Inspect a dataset folder");
  dataset->require_subcommand(1);
  CLI::App* info = dataset->add_subcommand(
      "info", "Per image: size, time, sun, view incidence, footprint, affine residual; per pair: angle");
  struct Args {
    std::string dir;
    bool json = false;
  };
  auto args = std::make_shared<Args>();
  info->add_option("DIR", args->dir, "DFC2019, Sat-NeRF JSON or GeoTIFF+RPC folder")->required();
  info->add_flag("--json", args->json, "Print the report as JSON on stdout");
  info->callback([args] {
    const io::Dataset ds = io::ReadDataset(args->dir);
    const io::DatasetReport report = io::BuildDatasetReport(ds);
    if (args->json) {
      std::cout << io::ToJson(report).dump(2) << "\n";
    } else {
      std::cout << io::ToText(report);
    }
  });
}

}  // namespace satsplat::cli
