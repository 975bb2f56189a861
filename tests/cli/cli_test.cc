#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "cli_helpers.h"
#include "util/atomic_file.h"

namespace satsplat::testing {
namespace {
namespace fs = std::filesystem;

fs::path FixtureFolder() {
  const fs::path d = fs::temp_directory_path() / ("satsplat_cli_fixture_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  fs::copy_file(fs::path(SATSPLAT_TEST_DATA_DIR) / "JAX_068_001_RGB.json", d / "JAX_068_001_RGB.json");
  return d;
}

int Lines(const std::string& s) { return int(std::count(s.begin(), s.end(), '\n')); }

TEST(DatasetInfo, JsonOnTheRealFixture) {
  const CommandResult r = RunSatsplat("dataset info " + FixtureFolder().string() + " --json");
  ASSERT_EQ(r.status, 0) << r.err;
  const auto j = nlohmann::json::parse(r.out);
  ASSERT_EQ(j["images"].size(), 1u);
  const auto& im = j["images"][0];
  for (const char* key :
       {"name", "width", "height", "acquisition_time", "sun_azimuth_deg", "sun_elevation_deg",
        "sun_computed_azimuth_deg", "sun_computed_elevation_deg", "incidence_zenith_deg", "incidence_azimuth_deg",
        "footprint_lonlat", "footprint_height_m", "affine_rms_px", "affine_max_px"}) {
    EXPECT_TRUE(im.contains(key)) << key;
  }
  EXPECT_EQ(im["width"], 746);
  EXPECT_LT(im["affine_rms_px"].get<double>(), 0.1);
  EXPECT_TRUE(j.contains("pairs"));
}

TEST(DatasetInfo, TextTableWarnsBelowTwelveImages) {
  const CommandResult r = RunSatsplat("dataset info " + FixtureFolder().string());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("JAX_068_001_RGB"), std::string::npos);
  EXPECT_NE(r.out.find("746x815"), std::string::npos);
  EXPECT_NE(r.out.find("warning: only 1 image(s)"), std::string::npos) << r.out;
}

TEST(DatasetInfo, BadInputsGiveOneLineAndExitOne) {
  const fs::path d = fs::temp_directory_path() / "satsplat_cli_bad";
  fs::remove_all(d);
  fs::create_directories(d / "empty");
  fs::create_directories(d / "json");
  WriteTextAtomically(d / "json" / "x.json", "{\"rpc\": {}}");
  struct Case {
    std::string arg, needle;
  } cases[] = {{(d / "missing").string(), "no such folder"},
               {(d / "empty").string(), "holds no satellite images"},
               {(d / "json").string(), "missing field 'rpc.row_offset'"}};
  for (const auto& c : cases) {
    const CommandResult r = RunSatsplat("dataset info " + c.arg);
    EXPECT_EQ(r.status, 1) << c.arg;
    EXPECT_EQ(Lines(r.err), 1) << r.err;
    EXPECT_NE(r.err.find(c.arg), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(c.needle), std::string::npos) << r.err;
    EXPECT_TRUE(r.out.empty()) << r.out;
  }
}

TEST(Cli, UnknownCommandIsAnError) {
  const CommandResult r = RunSatsplat("frobnicate");
  EXPECT_NE(r.status, 0);
  // With --help too (it used to print the main help and exit 0), and after a global option.
  for (const std::string args : {"nosuchcommand --help", "--log-level warn nosuchcommand -h"}) {
    const CommandResult h = RunSatsplat(args);
    EXPECT_EQ(h.status, 1) << args;
    EXPECT_NE(h.err.find("unknown command 'nosuchcommand'"), std::string::npos) << h.err;
    EXPECT_NE(h.err.find("reconstruct"), std::string::npos) << h.err;  // the commands are listed
  }
  // A real command's help still works.
  const CommandResult ok = RunSatsplat("--log-level warn reconstruct --help");
  EXPECT_EQ(ok.status, 0) << ok.err;
  EXPECT_NE(ok.out.find("--restart"), std::string::npos) << ok.out;
}

// `bench raster --backend`: the CPU's table as JSON naming its backend; a value that is no backend, a cuda that
// this machine cannot give, and no repeats are each one line and exit 1.
TEST(Cli, BenchRasterTimesTheBackendItIsGiven) {
  const CommandResult r = RunSatsplat("bench raster --json --repeats 1 --no-dense --backend cpu");
  ASSERT_EQ(r.status, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("backend").get<std::string>(), "cpu");
  ASSERT_EQ(j.at("workloads").size(), 3u);
  EXPECT_GT(j["workloads"][0]["tile_entries"].get<long long>(), j["workloads"][0]["surfels"].get<long long>());
  for (const auto& [args, expect] : std::vector<std::pair<std::string, std::string>>{
           {"bench raster --repeats 1 --backend gpu", "--backend expects auto, cpu or cuda, got 'gpu'"},
           {"bench raster --repeats 0", "--repeats must be >= 1"}}) {
    const CommandResult bad = RunSatsplat(args);
    EXPECT_EQ(bad.status, 1) << args << "\n" << bad.err;
    EXPECT_NE(bad.err.find(expect), std::string::npos) << args << "\n" << bad.err;
    EXPECT_EQ(Lines(bad.err), 1) << bad.err;
  }
  const CommandResult cuda = RunSatsplat("bench raster --repeats 1 --no-dense --backend cuda");
  if (cuda.status != 0) {  // no device (or no CUDA in the build): one line naming why
    EXPECT_EQ(cuda.status, 1) << cuda.err;
    EXPECT_NE(cuda.err.find("compute.backend = cuda:"), std::string::npos) << cuda.err;
    EXPECT_EQ(Lines(cuda.err), 1) << cuda.err;
  }
}

}  // namespace
}  // namespace satsplat::testing
