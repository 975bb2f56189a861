#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "cli_helpers.h"
#include "io/raster.h"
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

// `bench read`: a 16-bit image's size, its white (the reader's, RasterFile::VisibleWhite) and the centred
// window's size, with the times, as JSON; a file that is not there and a window of 0 are one line and exit 1.
TEST(Cli, BenchReadTimesTheWhiteAndAWindowOfTheImage) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_cli_bench_read_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  io::Image pan(300, 200, 1);
  for (int r = 0; r < 200; ++r)
    for (int c = 0; c < 300; ++c) pan.at(0, r, c) = float((r * 7 + c * 3) % 4000);
  io::GeoTiffOptions o;
  o.type = io::SampleType::kUInt16;
  io::WriteGeoTiff(d / "pan.tif", pan, o);
  const CommandResult r =
      RunSatsplat("bench read " + (d / "pan.tif").string() + " --window 64 --repeats 2 --json");
  ASSERT_EQ(r.status, 0) << r.err;
  const nlohmann::json j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j.at("width").get<int>(), 300);
  EXPECT_EQ(j.at("bits_per_sample").get<int>(), 16);
  EXPECT_DOUBLE_EQ(j.at("white").get<double>(), io::RasterFile(d / "pan.tif").VisibleWhite());
  EXPECT_EQ(j.at("window"), nlohmann::json({64, 64}));
  EXPECT_GE(j.at("white_ms").at("median").get<double>(), 0.0);
  for (const auto& [args, expect] : std::vector<std::pair<std::string, std::string>>{
           {"bench read " + (d / "none.tif").string(), (d / "none.tif").string()},
           {"bench read " + (d / "pan.tif").string() + " --window 0", "--window must be >= 1 pixel"}}) {
    const CommandResult bad = RunSatsplat(args);
    EXPECT_EQ(bad.status, 1) << args << "\n" << bad.err;
    EXPECT_NE(bad.err.find(expect), std::string::npos) << args << "\n" << bad.err;
    EXPECT_EQ(Lines(bad.err), 1) << bad.err;
  }
}

}  // namespace
}  // namespace satsplat::testing
