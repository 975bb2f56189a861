// The client (src/worker/client.h) against the Python reference worker (workers/python, python -m
// satsplat_worker) on the tiny random-weight models that workers/python/tests/tiny_models.py builds: what satsplat
// sees of the worker, through the same validation as any worker. Skipped where the worker environment
// (cluster/install-worker.sh) is absent.

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "test_main.h"
#include "test_util.h"
#include "util/atomic_file.h"
#include "worker/client.h"
#include "worker/files.h"

namespace satsplat::worker {
namespace {

namespace fs = std::filesystem;

const fs::path kVenv = SATSPLAT_WORKER_VENV;
const fs::path kWorkerDir = SATSPLAT_PYTHON_WORKER_DIR;
// The tiny CLIP's projection size (tiny_models.py, TINY_CLIP_DIM).
constexpr std::size_t kTinyClipDim = 12;
// A worker's start (importing torch) and a request on a tiny model take seconds; these bound a hung worker.
constexpr double kStartTimeoutSeconds = 300.0;
constexpr double kRequestTimeoutSeconds = 120.0;

bool VenvInstalled() {
  return fs::exists(kVenv / "bin" / "python") && fs::exists(kVenv / "satsplat-requirements.sha256");
}

#define EXPECT_HAS(text, part) EXPECT_NE(std::string(text).find(part), std::string::npos) << (text)

// A 96 x 72 RGB input with a shadow band and an alpha hole.
io::Image Render() {
  io::Image im(96, 72, 4, 1.0f);
  for (int r = 0; r < im.height; ++r)
    for (int c = 0; c < im.width; ++c) {
      for (int b = 0; b < 3; ++b)
        im.at(b, r, c) = (c < 30 ? 0.2f : 0.6f) + 0.1f * static_cast<float>((r * 7 + c * 3 + b) % 5) / 5.0f;
      if (r < 10 && c > 80) im.at(3, r, c) = 0.0f;
    }
  return im;
}

class PythonWorkerTest : public ::testing::Test {
 protected:
  // ctest runs each test in a process of its own: the models are built once, in a folder named by the
  // hash of tiny_models.py (a changed script builds anew), staged and renamed so that parallel tests never see
  // a half-built folder.
  static void SetUpTestSuite() {
    if (!VenvInstalled()) return;
    const fs::path script = kWorkerDir / "tests" / "tiny_models.py";
    const std::size_t hash = std::hash<std::string>{}(ReadTextFile(script));
    models_ = testing::SharedTempDir() / fmt::format("satsplat_python_worker_models_{:016x}", hash);
    if (fs::exists(models_ / "clip")) {
      built_ = true;
      return;
    }
    const fs::path staging = testing::FreshDir("python_worker", fmt::format("models_{}", ::getpid()));
    log_ = staging.parent_path() / fmt::format("satsplat_python_worker_models_{}.log", ::getpid());
    const std::string cmd = fmt::format("'{}' '{}' '{}' 2>'{}'", (kVenv / "bin" / "python").string(),
                                        script.string(), staging.string(), log_.string());
    built_ = std::system(cmd.c_str()) == 0;
    std::error_code ec;
    if (built_) fs::rename(staging, models_, ec);  // fails when a parallel test got there first: theirs is used
    fs::remove_all(staging, ec);
    built_ = built_ && fs::exists(models_ / "clip");
  }

  void SetUp() override {
    if (!VenvInstalled()) GTEST_SKIP() << kVenv << ": no worker environment (cluster/install-worker.sh)";
    ASSERT_TRUE(built_) << "tiny_models.py failed; see " << log_;
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = testing::FreshDir("python_worker", info->name());
    input_ = dir_ / "in.tif";
    WriteImage(input_, Render());
  }

  static WorkerOptions Python(const std::string& backend, const std::string& model,
                              const std::vector<std::string>& extra = {}) {
    WorkerOptions o;
    o.command = {
        (kVenv / "bin" / "python").string(), "-m", "satsplat_worker", "--backend", backend, "--device", "cpu"};
    o.command.insert(o.command.end(), extra.begin(), extra.end());
    o.model_dir = model.empty() ? "" : (models_ / model).string();
    o.environment = {{"PYTHONPATH", kWorkerDir.string()}};
    o.start_timeout_s = kStartTimeoutSeconds;
    o.request_timeout_s = kRequestTimeoutSeconds;
    o.max_restarts = 0;
    return o;
  }

  static fs::path models_, log_;
  static bool built_;
  fs::path dir_, input_;
};

fs::path PythonWorkerTest::models_, PythonWorkerTest::log_;
bool PythonWorkerTest::built_ = false;

TEST_F(PythonWorkerTest, DepthAnythingReportsDisparityOfTheRequestedSize) {
  WorkerOptions o = Python("depth-anything-v2", "depth-anything-v2");
  o.required_ops = {Op::kDepth};
  WorkerClient client(o);
  client.Start();
  EXPECT_EQ(client.handshake().backend, "depth-anything-v2");
  const DepthResult d = client.Depth(input_, dir_ / "depth.tif", {48, 36});
  EXPECT_EQ(d.kind, DepthKind::kDisparity);
  EXPECT_EQ(d.info.attempts, 1);
  const io::Image map = io::RasterFile(dir_ / "depth.tif").Read();
  ASSERT_EQ(map.bands, 1);
  EXPECT_EQ(map.width, 48);
  EXPECT_EQ(map.height, 36);
  float lo = map.data[0], hi = map.data[0];
  for (float v : map.data) {
    ASSERT_TRUE(std::isfinite(v));
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  EXPECT_LT(lo, hi);
}

TEST_F(PythonWorkerTest, FluxRefinesAndClipEmbeds) {
  WorkerOptions flux = Python(
      "flux2-klein", "flux2-klein-no-text-encoder",
      {"--prompt-embeds", (models_ / "flux2-klein-no-text-encoder" / "prompt_embeds.safetensors").string()});
  flux.required_ops = {Op::kRefine};
  WorkerClient refiner(flux);
  refiner.Start();
  RefineParams params;
  params.prompt = "Restored satellite photo";
  params.seed = 11;
  refiner.Refine(input_, dir_ / "refined.tif", params);  // the client validated 3 bands in [0, 1], 96 x 72
  EXPECT_NO_THROW(ValidateImage(dir_ / "refined.tif", 3, 96, 72, true));

  WorkerClient embedder(Python("clip", "clip"));
  embedder.Start();
  const EmbedResult e = embedder.Embed(input_, dir_ / "features.npy");
  EXPECT_EQ(e.features.size(), kTinyClipDim);
  EXPECT_EQ(ReadNpy(dir_ / "features.npy"), e.features);
}

TEST_F(PythonWorkerTest, AMissingOrWrongModelFolderFailsAtStart) {
  const std::string missing = testing::AnyErrorOf([&] { WorkerClient(Python("clip", "no-such-model")).Start(); });
  EXPECT_HAS(missing, "no-such-model: the worker's model folder does not exist");
  // A folder of another model: the worker exits before its handshake, and its message is quoted.
  WorkerOptions wrong_folder = Python("clip", "depth-anything-v2");
  wrong_folder.log_path = (dir_ / "worker.log").string();  // the error quotes its last line
  const std::string wrong = testing::AnyErrorOf([&] { WorkerClient(wrong_folder).Start(); });
  EXPECT_HAS(wrong, "exited with status 2 before its handshake");
  EXPECT_HAS(wrong, "holds a 'depth_anything' model, not a CLIP model");
}

}  // namespace
}  // namespace satsplat::worker
