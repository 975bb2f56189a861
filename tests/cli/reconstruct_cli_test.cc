#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "cli_helpers.h"

namespace satsplat::testing {
namespace {
namespace fs = std::filesystem;

const fs::path& Scene() {
  static const fs::path dir = [] {
    const fs::path d = fs::temp_directory_path() / ("satsplat_cli_rec_scene_" + std::to_string(::getpid()));
    fs::remove_all(d);
    const CommandResult r = RunSatsplat("--log-level warn synth --preset tiny --seed 5 --out " + d.string());
    EXPECT_EQ(r.status, 0) << r.err;
    return d;
  }();
  return dir;
}

TEST(ReconstructCli, RunsTheTileJobWithSetOverrides) {
  const fs::path out = fs::temp_directory_path() / ("satsplat_cli_rec_out_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const CommandResult r = RunSatsplat(
      "reconstruct " + Scene().string() + " --out " + out.string() + " --init-dsm " +
      (Scene() / "init" / "SYN_005_DSM_init.tif").string() +
      " --set optimise.iterations=4 --set refine.enabled=false --set export.renders=false --set job.log_every=2");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("MAE_reg"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("optimise      4/4"), std::string::npos) << r.err;  // plain progress lines off a terminal
  const auto m = nlohmann::json::parse(ReadTextFile(out / "metrics.json"));
  EXPECT_EQ(m["iterations"], 4);
  EXPECT_TRUE(fs::exists(out / "dsm.tif"));
  EXPECT_NE(ReadTextFile(out / "job.toml").find("iterations = 4"), std::string::npos);
  // The report, written at the end, and its path printed.
  EXPECT_NE(r.out.find("reconstruct: report " + (out / "report" / "index.html").string()), std::string::npos)
      << r.out;
  EXPECT_TRUE(fs::exists(out / "report" / "index.html"));
}

TEST(ReconstructCli, BadConfigurationIsOneLineAndExitOne) {
  const fs::path out = fs::temp_directory_path() / ("satsplat_cli_rec_bad_" + std::to_string(::getpid()));
  fs::remove_all(out);
  const CommandResult r =
      RunSatsplat("reconstruct " + Scene().string() + " --out " + out.string() + " --set optimise.iterashuns=3");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("unknown configuration key 'optimise.iterashuns'"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  const CommandResult h = RunSatsplat("reconstruct --help-config");
  EXPECT_EQ(h.status, 0);
  EXPECT_NE(h.out.find("optimise.iterations = 12000"), std::string::npos);
  EXPECT_NE(h.out.find("optimise.weights.shadow = 0.01"), std::string::npos);
}

}  // namespace
}  // namespace satsplat::testing
