// satsplat depth: the maps of a synthetic dataset from the fake worker's `depth` (the input's first band,
// reported as disparity), turned into satsplat's depth and found by the dataset reader; and failures that leave
// nothing behind.

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>

#include "cli_helpers.h"
#include "io/dataset.h"
#include "io/raster.h"

namespace satsplat::testing {
namespace {
namespace fs = std::filesystem;

// Per process: ctest runs this binary's tests in parallel processes, each making its own dataset.
fs::path Fresh(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  return d;
}

// A tiny synthetic dataset without its simulated depth maps, made once.
fs::path Dataset() {
  static const fs::path dir = [] {
    const fs::path d = Fresh("satsplat_cli_depth_dataset");
    const CommandResult r =
        RunSatsplat("--log-level warn synth --preset tiny --seed 4 --no-mono-depth --out " + d.string());
    EXPECT_EQ(r.status, 0) << r.err;
    return d;
  }();
  return dir;
}

// The folder's entries that are temporary files (".tmp-*").
std::vector<std::string> Temporaries(const fs::path& dir) {
  std::vector<std::string> t;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().rfind(".tmp-", 0) == 0) t.push_back(e.path().filename().string());
  return t;
}

TEST(DepthCli, WritesEveryImagesMapAsDepthFromTheWorkersDisparity) {
  const fs::path data = Dataset(), out = Fresh("satsplat_cli_depth_out") / "depth";
  const CommandResult r = RunSatsplat("--log-level warn depth " + data.string() + " --worker '" +
                                      std::string(FAKE_WORKER_EXE) + " good' --out " + out.string());
  ASSERT_EQ(r.status, 0) << r.err;
  const io::Dataset ds = io::ReadDataset(data);
  ASSERT_FALSE(ds.images.empty());
  for (const io::SatImage& im : ds.images) {
    EXPECT_TRUE(im.depth_path.empty()) << "the dataset had no maps of its own";
    const io::RasterFile image(im.image_path), map(out / (im.name + ".tif"));
    ASSERT_EQ(map.bands(), 1);
    ASSERT_EQ(map.width(), image.width());
    ASSERT_EQ(map.height(), image.height());
    // The fake worker's disparity is the visible picture's red; satsplat's depth is its maximum less it.
    const io::Image red = io::ReadVisibleWindow(image, 0, 0, image.width(), image.height());
    const io::Image depth = map.Read();
    const float top = *std::max_element(red.data.begin(), red.data.begin() + depth.data.size());
    for (std::size_t k = 0; k < depth.data.size(); ++k) ASSERT_FLOAT_EQ(depth.data[k], top - red.data[k]) << k;
  }
  EXPECT_TRUE(Temporaries(out.parent_path()).empty());
}

TEST(DepthCli, TheDefaultOutIsWhereTheDatasetReaderFindsTheMaps) {
  const fs::path data = Fresh("satsplat_cli_depth_default");
  fs::copy(Dataset(), data, fs::copy_options::recursive);
  const CommandResult r = RunSatsplat("--log-level warn depth " + data.string() + " --worker '" +
                                      std::string(FAKE_WORKER_EXE) + " good'");
  ASSERT_EQ(r.status, 0) << r.err;
  for (const io::SatImage& im : io::ReadDataset(data).images)
    EXPECT_EQ(im.depth_path, data / "depth" / (im.name + ".tif")) << im.name;
}

TEST(DepthCli, AWorkerWithoutDepthOrOneThatCrashesLeavesNothing) {
  const fs::path root = Fresh("satsplat_cli_depth_fail");
  fs::create_directories(root);
  const CommandResult classical =
      RunSatsplat("--log-level warn depth " + Dataset().string() + " --worker '" + std::string(SATSPLAT_EXE) +
                  " worker --backend classical' --out " + (root / "a").string());
  EXPECT_NE(classical.status, 0);
  EXPECT_NE(classical.err.find("cannot 'depth'"), std::string::npos) << classical.err;
  const CommandResult crash = RunSatsplat("--log-level warn depth " + Dataset().string() + " --worker '" +
                                          std::string(FAKE_WORKER_EXE) + " crash' --out " + (root / "b").string());
  EXPECT_NE(crash.status, 0);
  EXPECT_NE(crash.err.find("failed on 'depth'"), std::string::npos) << crash.err;
  const CommandResult missing =
      RunSatsplat("--log-level warn depth " + Dataset().string() + " --worker '" + std::string(FAKE_WORKER_EXE) +
                  " good' --model " + (root / "no-model").string() + " --out " + (root / "c").string());
  EXPECT_NE(missing.status, 0);
  EXPECT_NE(missing.err.find("the worker's model folder does not exist"), std::string::npos) << missing.err;
  EXPECT_TRUE(fs::is_empty(root)) << "no output folder, no staging folder";
}

}  // namespace
}  // namespace satsplat::testing
