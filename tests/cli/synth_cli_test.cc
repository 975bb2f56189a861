#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "cli_helpers.h"

namespace satsplat::testing {
namespace {
namespace fs = std::filesystem;

fs::path Fresh(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / name;
  fs::remove_all(d);
  return d;
}

TEST(SynthCli, GdalinfoShowsTheRpcAndDatasetInfoReadsIt) {
  const fs::path out = Fresh("satsplat_cli_synth_tiny");
  const CommandResult r = RunSatsplat("--log-level warn synth --preset tiny --seed 3 --out " + out.string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("RPC fit residual"), std::string::npos);
  const std::string gdalinfo = "gdalinfo " + (out / "SYN_003_001_RGB.tif").string() + " > " +
                               (out.parent_path() / "satsplat_gdalinfo.txt").string();
  ASSERT_EQ(std::system(gdalinfo.c_str()), 0);
  const std::string info = ReadTextFile(out.parent_path() / "satsplat_gdalinfo.txt");
  EXPECT_NE(info.find("RPC Metadata"), std::string::npos);
  EXPECT_NE(info.find("LINE_NUM_COEFF"), std::string::npos);
  EXPECT_NE(info.find("SUN_AZIMUTH"), std::string::npos);
  const CommandResult d = RunSatsplat("dataset info " + out.string() + " --json");
  ASSERT_EQ(d.status, 0) << d.err;
  EXPECT_EQ(nlohmann::json::parse(d.out)["images"].size(), 12u);
}

TEST(SynthCli, BadArgumentsAreRefused) {
  EXPECT_NE(RunSatsplat("synth --preset huge --out " + Fresh("satsplat_cli_synth_bad").string()).status, 0);
  const fs::path busy = Fresh("satsplat_cli_synth_busy");
  fs::create_directories(busy);
  WriteTextAtomically(busy / "x.txt", "x");
  const CommandResult r = RunSatsplat("synth --preset tiny --out " + busy.string());
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("exists and is not an empty folder"), std::string::npos) << r.err;
}

// Every preset reads back through `satsplat dataset info` (about 20 s: labelled slow).
TEST(SynthCliSlow, SmallAndJaxLikeReadBack) {
  for (const std::string preset : {"small", "jax-like"}) {
    const fs::path out = Fresh("satsplat_cli_synth_" + preset);
    ASSERT_EQ(RunSatsplat("--log-level warn synth --preset " + preset + " --seed 1 --out " + out.string()).status,
              0);
    const CommandResult d = RunSatsplat("dataset info " + out.string() + " --json");
    ASSERT_EQ(d.status, 0) << d.err;
    const auto j = nlohmann::json::parse(d.out);
    EXPECT_EQ(j["images"].size(), preset == "small" ? 16u : 20u);
    for (const auto& im : j["images"]) EXPECT_LT(im["affine_rms_px"].get<double>(), 0.1);
    fs::remove_all(out);
  }
}

}  // namespace
}  // namespace satsplat::testing
