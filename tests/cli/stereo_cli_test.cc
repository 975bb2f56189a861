// satsplat stereo: a DSM from the images alone, scored by satsplat eval dsm against the synthetic truth.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cli_helpers.h"

namespace satsplat::testing {
namespace {
namespace fs = std::filesystem;
using nlohmann::json;

struct Scene {
  fs::path dir;
  std::string aoi;  // E0,N0,E1,N1 of the synthetic AOI
};

const Scene& Tiny() {
  static const Scene scene = [] {
    Scene s;
    s.dir = fs::temp_directory_path() / ("satsplat_cli_stereo_" + std::to_string(::getpid()));
    fs::remove_all(s.dir);
    const CommandResult r = RunSatsplat("--log-level warn synth --preset tiny --seed 3 --out " + s.dir.string());
    EXPECT_EQ(r.status, 0) << r.err;
    const json t = json::parse(ReadTextFile(s.dir / "synth_truth.json"));
    const double h = t["aoi_m"].get<double>() / 2, e = t["tile_origin_utm"][0], n = t["tile_origin_utm"][1];
    s.aoi = fmt::format("{},{},{},{}", e - h, n - h, e + h, n + h);
    return s;
  }();
  return scene;
}

TEST(StereoCli, ADsmFromTheImagesAloneBeatsTheSyntheticInitialDsm) {
  const Scene& s = Tiny();
  const fs::path out = s.dir / "stereo" / "dsm.tif";
  CommandResult r = RunSatsplat("--log-level warn stereo " + s.dir.string() + " --out " + out.string() +
                                " --aoi " + s.aoi + " --json " + (s.dir / "stereo" / "report.json").string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("completeness"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(s.dir / "stereo" / "dsm_count.tif"));
  const json report = json::parse(ReadTextFile(s.dir / "stereo" / "report.json"));
  EXPECT_GE(report["pairs"].size(), 2u);
  EXPECT_GT(report["completeness"].get<double>(), 0.85);  // the goal before filling
  auto mae = [&](const fs::path& pred) {
    const fs::path j = s.dir / (pred.stem().string() + "_eval.json");
    const CommandResult e = RunSatsplat("--log-level warn eval dsm --pred " + pred.string() + " --gt " +
                                        (s.dir / "SYN_003_DSM.tif").string() + " --gt-txt " +
                                        (s.dir / "SYN_003_DSM.txt").string() + " --json " + j.string());
    EXPECT_EQ(e.status, 0) << e.err;
    return json::parse(ReadTextFile(j))["mae_reg_m"].get<double>();
  };
  const double stereo = mae(out), init = mae(s.dir / "init" / "SYN_003_DSM_init.tif");
  std::cerr << "stereo MAE_reg " << stereo << " m, synthetic init DSM " << init << " m\n";
  EXPECT_LT(stereo, 1.2);   // the goal on `small`
  EXPECT_LT(stereo, init);  // and better than the synthetic photogrammetry-like DSM here
}

TEST(StereoCli, BadAreasAreOneLineAndExitOne) {
  const Scene& s = Tiny();
  CommandResult r =
      RunSatsplat("stereo " + s.dir.string() + " --out " + (s.dir / "x.tif").string() + " --aoi 1,2,3");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("needs 4 comma-separated numbers"), std::string::npos) << r.err;
  r = RunSatsplat("stereo " + s.dir.string() + " --out " + (s.dir / "x.tif").string() +
                  " --aoi 500000,3000000,500064,3000064");
  EXPECT_EQ(r.status, 1) << r.out;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_FALSE(fs::exists(s.dir / "x.tif"));
}

TEST(StereoCli, ABiasCauchyScaleOutsideItsRangeIsACommandLineError) {
  const Scene& s = Tiny();
  for (const char* v : {"-1", "200"}) {
    const CommandResult r = RunSatsplat("stereo " + s.dir.string() + " --out " + (s.dir / "y.tif").string() +
                                        " --bias-cauchy-px " + v);
    EXPECT_NE(r.status, 0) << v;
    EXPECT_NE(r.status, 1) << v;  // CLI11's status for a bad command line (docs/reliability.md), not a run's
    EXPECT_NE(r.err.find(std::string("--bias-cauchy-px: Value ") + v + " not in range"), std::string::npos)
        << r.err;
    EXPECT_FALSE(fs::exists(s.dir / "y.tif"));
  }
}

}  // namespace
}  // namespace satsplat::testing
