// `satsplat eval dsm` end to end: the executable, its JSON and PNGs, and its one-line errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "cli_helpers.h"
#include "dsm_files.h"
#include "util/atomic_file.h"

namespace satsplat::eval {
namespace {
namespace fs = std::filesystem;
using satsplat::testing::CommandResult;
using satsplat::testing::RunSatsplat;
using namespace testing;

std::string Args(const DsmFixture& f) {
  return "eval dsm --pred " + f.pred.string() + " --gt " + f.gt.string() + " --gt-txt " + f.gt_txt.string() +
         " --cls " + f.cls.string();
}

TEST(EvalDsmCli, JsonTextAndQuicklooks) {
  const DsmFixture f = WriteFixture("cli_full");
  const fs::path json = f.dir / "report" / "R.json";
  fs::create_directories(json.parent_path());
  const fs::path pngs = f.dir / "pngs";
  const CommandResult r = RunSatsplat(Args(f) + " --json " + json.string() + " --out-dir " + pngs.string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("MAE_reg"), std::string::npos) << r.out;
  const auto j = nlohmann::json::parse(ReadTextFile(json));
  EXPECT_LT(j["mae_reg_m"].get<double>(), 0.05);
  EXPECT_GT(j["mae_m"].get<double>(), 1.0);
  EXPECT_NEAR(j["offset_m"][0].get<double>(), 1.5, 0.05);
  EXPECT_NEAR(j["offset_m"][1].get<double>(), -1.0, 0.05);
  EXPECT_NEAR(j["offset_m"][2].get<double>(), 2.0, 0.02);
  for (const char* key : {"rmse_m", "median_ae_m", "completeness", "buildings", "dsmr", "quicklooks"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
  EXPECT_TRUE(j["buildings"].is_object());
  EXPECT_TRUE(fs::exists(pngs / "pred_dsm_error.png"));
  EXPECT_TRUE(fs::exists(pngs / "pred_dsm_dsm.png"));
  EXPECT_EQ(j["quicklooks"]["dsm_png"], (pngs / "pred_dsm_dsm.png").string());
  EXPECT_EQ(std::distance(fs::directory_iterator(json.parent_path()), fs::directory_iterator()), 1);
}

TEST(EvalDsmCli, QuicklooksDefaultBesideTheJsonOrThePrediction) {
  const DsmFixture f = WriteFixture("cli_default");
  const fs::path json_dir = f.dir / "out";
  fs::create_directories(json_dir);
  ASSERT_EQ(RunSatsplat(Args(f) + " --json " + (json_dir / "R.json").string()).status, 0);
  EXPECT_TRUE(fs::exists(json_dir / "pred_dsm_error.png"));
  ASSERT_EQ(RunSatsplat(Args(f)).status, 0);
  EXPECT_TRUE(fs::exists(f.dir / "pred_dsm_dsm.png"));
  const DsmFixture g = WriteFixture("cli_nopng");
  ASSERT_EQ(RunSatsplat(Args(g) + " --no-png").status, 0);
  EXPECT_FALSE(fs::exists(g.dir / "pred_dsm_dsm.png"));
}

TEST(EvalDsmCli, BadInputIsOneLineNamingTheFileAndNoReport) {
  const DsmFixture f = WriteFixture("cli_bad");
  const fs::path json = f.dir / "R.json";
  const fs::path missing = f.dir / "nope.tif";
  const CommandResult r =
      RunSatsplat("eval dsm --pred " + missing.string() + " --gt " + f.gt.string() + " --json " + json.string());
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find(missing.string()), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(json));
  // Bad option values are refused before anything is read.
  const CommandResult clip = RunSatsplat(Args(f) + " --clip -1");
  EXPECT_NE(clip.status, 0);
  EXPECT_NE(clip.err.find("clip"), std::string::npos) << clip.err;
  // A required option missing is a usage error.
  EXPECT_NE(RunSatsplat("eval dsm --pred " + f.pred.string()).status, 0);
}

}  // namespace
}  // namespace satsplat::eval
