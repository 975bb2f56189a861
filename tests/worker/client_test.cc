// The client against the in-tree worker (`satsplat worker`) and against fake_worker (fake_worker.cc), which
// misbehaves on request. Every failure must be one clear satsplat::Error and leave nothing under the output name
// (nor a temporary file beside it).

#include "worker/client.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "test_util.h"
#include "util/atomic_file.h"
#include "worker/backends.h"
#include "worker/files.h"

namespace satsplat::worker {
namespace {

namespace fs = std::filesystem;

// The hang and silence tests wait this long (short, and far above a healthy fake worker's few milliseconds).
constexpr double kShortTimeoutSeconds = 1.0;

#define EXPECT_HAS(text, part) EXPECT_NE(std::string(text).find(part), std::string::npos) << (text)

WorkerOptions Fake(const std::string& mode, const std::vector<std::string>& extra = {}) {
  WorkerOptions o;
  o.command = {FAKE_WORKER_EXE, mode};
  o.command.insert(o.command.end(), extra.begin(), extra.end());
  o.max_restarts = 0;
  o.request_timeout_s = 30;
  o.start_timeout_s = 30;
  return o;
}

WorkerOptions InTree(const std::string& backend) {
  WorkerOptions o;
  o.command = {SATSPLAT_EXE, "--log-level", "warn", "worker", "--backend", backend};
  return o;
}

// A 32 x 24 RGB (or RGBA) input with a shadow square, written as a protocol input.
io::Image Scene(int bands) {
  io::Image im(32, 24, bands, 1.0f);
  for (int r = 0; r < im.height; ++r)
    for (int c = 0; c < im.width; ++c) {
      const bool shadow = c >= 8 && c < 20 && r >= 6 && r < 16;
      for (int b = 0; b < 3; ++b) im.at(b, r, c) = shadow ? 0.2f : 0.6f + 0.05f * static_cast<float>(b);
    }
  return im;
}

// The folder holds exactly `names` (no output, no temporary file).
void ExpectOnly(const fs::path& dir, std::vector<std::string> names) {
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir)) found.push_back(e.path().filename().string());
  std::sort(found.begin(), found.end());
  std::sort(names.begin(), names.end());
  EXPECT_EQ(found, names);
}

class WorkerClientTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = testing::FreshDir("worker_client", info->name());
    input_ = dir_ / "in.tif";
    output_ = dir_ / "out.tif";
    WriteImage(input_, Scene(3));
  }
  fs::path dir_, input_, output_;
};

TEST_F(WorkerClientTest, IdentityHandshakeAndRefineRoundTrip) {
  WorkerClient client(InTree("identity"));
  client.Start();
  EXPECT_EQ(client.handshake().protocol, "satsplat-worker");
  EXPECT_EQ(client.handshake().version, 1);
  EXPECT_EQ(client.handshake().backend, "identity");
  EXPECT_TRUE(client.handshake().Has(Op::kRefine));
  RefineParams params;
  params.prompt = "a sharp satellite image";
  params.seed = 3;
  const CallInfo info = client.Refine(input_, output_, params);
  EXPECT_EQ(info.attempts, 1);
  EXPECT_GE(info.worker_seconds, 0.0);
  EXPECT_EQ(io::RasterFile(output_).Read().data, Scene(3).data);
  params.width = 16;
  params.height = 12;
  client.Refine(input_, dir_ / "small.tif", params);
  EXPECT_NO_THROW(ValidateImage(dir_ / "small.tif", 3, 16, 12, true));
  client.Shutdown();
  EXPECT_FALSE(client.running());
  ExpectOnly(dir_, {"in.tif", "out.tif", "small.tif"});
}

TEST_F(WorkerClientTest, ClassicalKeepsAnImageWithoutHolesAndFillsAHole) {
  WorkerOptions o = InTree("classical");
  o.required_ops = {Op::kRefine, Op::kEmbed};
  WorkerClient client(o);
  client.Start();
  EXPECT_EQ(client.handshake().backend, "classical");
  client.Refine(input_, output_, {});
  const io::Image kept = io::RasterFile(output_).Read(), in = Scene(3);
  for (std::size_t i = 0; i < in.data.size(); ++i) ASSERT_NEAR(kept.data[i], in.data[i], 0.01f) << i;

  io::Image holed = Scene(4);
  for (int r = 18; r < 22; ++r)
    for (int c = 24; c < 28; ++c) {
      holed.at(3, r, c) = 0.0f;
      for (int b = 0; b < 3; ++b) holed.at(b, r, c) = std::numeric_limits<float>::quiet_NaN();
    }
  WriteImage(dir_ / "holed.tif", holed);
  client.Refine(dir_ / "holed.tif", dir_ / "filled.tif", {});
  const io::Image filled = io::RasterFile(dir_ / "filled.tif").Read();
  for (int r = 18; r < 22; ++r)
    for (int c = 24; c < 28; ++c) EXPECT_NEAR(filled.at(1, r, c), 0.65f, 0.02f) << c << "," << r;

  const EmbedResult e = client.Embed(input_, dir_ / "e.npy");
  EXPECT_EQ(e.features.size(), std::size_t(kClassicalEmbedGrid * kClassicalEmbedGrid * 3 * 2));
  EXPECT_EQ(ReadNpy(dir_ / "e.npy"), e.features);
}

TEST_F(WorkerClientTest, ClassicalLacksDepthAndStartSaysSo) {
  WorkerOptions o = InTree("classical");
  o.required_ops = {Op::kDepth};
  WorkerClient client(o);
  EXPECT_HAS(testing::AnyErrorOf([&] { client.Start(); }),
             "(backend 'classical') cannot 'depth'; its capabilities: refine, embed");
}

TEST_F(WorkerClientTest, GoodFakeWorkerDoesEveryOp) {
  WorkerClient client(Fake("good"));
  client.Start();
  const DepthResult d = client.Depth(input_, dir_ / "d.tif");
  EXPECT_EQ(d.kind, DepthKind::kDisparity);
  EXPECT_NO_THROW(ValidateImage(dir_ / "d.tif", 1, 32, 24, false));
  EXPECT_EQ(client.Embed(input_, dir_ / "e.npy").features.size(), 3u);
  client.Refine(input_, output_, {});
  ExpectOnly(dir_, {"in.tif", "out.tif", "d.tif", "e.npy"});
}

TEST_F(WorkerClientTest, TheRanksGpuReachesTheWorker) {
  WorkerOptions o = Fake("backend-env");
  o.environment = CudaVisibleDevices(1, "4,5,6");
  WorkerClient client(o);
  client.Start();
  EXPECT_EQ(client.handshake().backend, "env:5");
}

TEST(CudaVisibleDevices, MapsOurDeviceNumbersThroughOurList) {
  using Env = std::vector<std::pair<std::string, std::string>>;
  EXPECT_EQ(CudaVisibleDevices(-1, "0,1"), Env{});
  EXPECT_EQ(CudaVisibleDevices(2, nullptr), (Env{{"CUDA_VISIBLE_DEVICES", "2"}}));
  EXPECT_EQ(CudaVisibleDevices(0, ""), (Env{{"CUDA_VISIBLE_DEVICES", "0"}}));
  EXPECT_EQ(CudaVisibleDevices(0, "GPU-8a1f,GPU-77c2"), (Env{{"CUDA_VISIBLE_DEVICES", "GPU-8a1f"}}));
  EXPECT_EQ(CudaVisibleDevices(1, "2, 3"), (Env{{"CUDA_VISIBLE_DEVICES", "3"}}));
  EXPECT_HAS(testing::AnyErrorOf([] { CudaVisibleDevices(2, "3,4"); }),
             "GPU 2 is past the end of CUDA_VISIBLE_DEVICES=3,4");
}

// ---- Start() failures -------------------------------------------------------------------------------------

TEST_F(WorkerClientTest, NonexistentExecutableFailsInStart) {
  WorkerOptions o;
  o.command = {(dir_ / "no-such-worker").string(), "--backend", "x"};
  EXPECT_HAS(testing::AnyErrorOf([&] { WorkerClient(o).Start(); }), "the worker's executable does not exist");
  o.command = {"satsplat-no-such-worker-in-path"};
  EXPECT_HAS(testing::AnyErrorOf([&] { WorkerClient(o).Start(); }),
             "the worker's executable 'satsplat-no-such-worker-in-path' is not in PATH");
}

TEST_F(WorkerClientTest, NonexistentModelFolderFailsInStart) {
  WorkerOptions o = InTree("classical");
  o.model_dir = (dir_ / "models" / "flux2-klein").string();
  EXPECT_EQ(testing::AnyErrorOf([&] { WorkerClient(o).Start(); }),
            o.model_dir + ": the worker's model folder does not exist");
  fs::create_directories(o.model_dir);
  WorkerClient client(o);  // an existing folder is passed as --model and accepted
  EXPECT_NO_THROW(client.Start());
}

TEST_F(WorkerClientTest, ExitAtStartFailsInStartQuotingTheLog) {
  WorkerOptions o = Fake("exit-at-start");
  o.log_path = (dir_ / "logs" / "worker.log").string();
  const std::string e = testing::AnyErrorOf([&] { WorkerClient(o).Start(); });
  EXPECT_HAS(e, "exited with status 3 before its handshake");
  EXPECT_HAS(e, "ends: fake worker: cannot load the model (fake)");
}

TEST_F(WorkerClientTest, WrongProtocolVersionFailsInStart) {
  EXPECT_HAS(testing::AnyErrorOf([&] { WorkerClient(Fake("wrong-version")).Start(); }),
             "(backend 'fake') speaks protocol version 2, this satsplat speaks version 1");
  EXPECT_HAS(testing::AnyErrorOf([&] { WorkerClient(Fake("not-protocol")).Start(); }),
             "speaks protocol 'other-protocol', expected 'satsplat-worker'");
}

TEST_F(WorkerClientTest, SilenceFailsInStartAfterTheStartTimeout) {
  WorkerOptions o = Fake("silent");
  o.start_timeout_s = kShortTimeoutSeconds;
  EXPECT_HAS(testing::AnyErrorOf([&] { WorkerClient(o).Start(); }),
             "printed no handshake within 1 s (start_timeout_s)");
}

TEST_F(WorkerClientTest, GarbageBeforeTheHandshakeFailsInStart) {
  WorkerOptions o;
  o.command = {"/bin/sh", "-c", "echo 'Loading model...'; sleep 5"};
  EXPECT_HAS(
      testing::AnyErrorOf([&] { WorkerClient(o).Start(); }),
      "does not speak the satsplat worker protocol: the worker's handshake is not JSON: 'Loading model...'");
}

// ---- request failures: a clear error, and nothing under the output name ----------------------------------

TEST_F(WorkerClientTest, CrashMidRequestIsAClearErrorAndLeavesNothing) {
  WorkerOptions o = Fake("crash");
  o.max_restarts = 1;
  WorkerClient client(o);
  client.Start();
  const std::string e = testing::AnyErrorOf([&] { client.Refine(input_, output_, {}); });
  EXPECT_HAS(e, "failed on 'refine' of " + input_.string() + " after 2 attempt(s): it was killed by signal 6");
  EXPECT_EQ(client.restarts(), 1);
  ExpectOnly(dir_, {"in.tif"});
}

TEST_F(WorkerClientTest, CrashOnceRecoversByARestart) {
  WorkerOptions o = Fake("crash-once", {(dir_ / "state").string()});
  o.max_restarts = 1;
  WorkerClient client(o);
  client.Start();
  const CallInfo info = client.Refine(input_, output_, {});
  EXPECT_EQ(info.attempts, 2);
  EXPECT_EQ(client.restarts(), 1);
  EXPECT_EQ(io::RasterFile(output_).Read().data, Scene(3).data);
  ExpectOnly(dir_, {"in.tif", "out.tif", "state"});
}

TEST_F(WorkerClientTest, GarbageReplyIsAClearError) {
  WorkerClient client(Fake("garbage"));
  client.Start();
  EXPECT_HAS(testing::AnyErrorOf([&] { client.Refine(input_, output_, {}); }),
             "after 1 attempt(s): the worker's reply is not JSON: 'Loading pipeline components");
  ExpectOnly(dir_, {"in.tif"});
}

TEST_F(WorkerClientTest, ReplyToAnotherIdIsAClearError) {
  WorkerClient client(Fake("wrong-id"));
  client.Start();
  EXPECT_HAS(testing::AnyErrorOf([&] { client.Refine(input_, output_, {}); }), "it answered id 101 to request 1");
  ExpectOnly(dir_, {"in.tif"});
}

TEST_F(WorkerClientTest, WrongSizeIsAClearErrorWithoutRestart) {
  WorkerOptions o = Fake("wrong-size");
  o.max_restarts = 2;
  WorkerClient client(o);
  client.Start();
  RefineParams p;
  p.width = 64;
  p.height = 48;
  const std::string e = testing::AnyErrorOf([&] { client.Refine(input_, output_, p); });
  EXPECT_HAS(e, "returned an invalid output for 'refine' of " + input_.string());
  EXPECT_HAS(e, output_.string() + ": is 32x24, expected the requested 64x48");
  EXPECT_EQ(client.restarts(), 0);
  EXPECT_HAS(testing::AnyErrorOf([&] { client.Depth(input_, dir_ / "d.tif"); }),
             "is 16x12, expected the requested 32x24");
  ExpectOnly(dir_, {"in.tif"});
}

TEST_F(WorkerClientTest, NonFiniteOutputIsAClearError) {
  WorkerClient client(Fake("nan"));
  client.Start();
  EXPECT_HAS(testing::AnyErrorOf([&] { client.Refine(input_, output_, {}); }), "has a non-finite value at pixel");
  ExpectOnly(dir_, {"in.tif"});
}

TEST_F(WorkerClientTest, ErrorReplyIsPassedOnAndTheWorkerKeepsRunning) {
  WorkerClient client(Fake("error-reply"));
  client.Start();
  EXPECT_HAS(testing::AnyErrorOf([&] { client.Refine(input_, output_, {}); }),
             "(backend 'fake') could not 'refine' " + input_.string() + ": CUDA out of memory (fake)");
  EXPECT_TRUE(client.running());
  EXPECT_EQ(client.restarts(), 0);
  ExpectOnly(dir_, {"in.tif"});
}

TEST_F(WorkerClientTest, HangPastTheTimeoutIsAClearError) {
  WorkerOptions o = Fake("hang");
  o.request_timeout_s = kShortTimeoutSeconds;
  WorkerClient client(o);
  client.Start();
  EXPECT_HAS(testing::AnyErrorOf([&] { client.Refine(input_, output_, {}); }),
             "after 1 attempt(s): no reply within 1 s (request_timeout_s)");
  EXPECT_FALSE(client.running());  // killed
  ExpectOnly(dir_, {"in.tif"});
}

TEST_F(WorkerClientTest, ExitAtRestartIsAClearError) {
  WorkerOptions o = Fake("crash-then-exit", {(dir_ / "state").string()});
  o.max_restarts = 2;
  WorkerClient client(o);
  client.Start();
  const std::string e = testing::AnyErrorOf([&] { client.Refine(input_, output_, {}); });
  EXPECT_HAS(e, "could not be restarted");
  EXPECT_HAS(e, "exited with status 3 before its handshake");
  EXPECT_HAS(e, "(the failure before: it was killed by signal 6");
  ExpectOnly(dir_, {"in.tif", "state"});
}

TEST_F(WorkerClientTest, MissingInputOrOutputFolderFailsBeforeTheWorker) {
  WorkerClient client(Fake("good"));
  client.Start();
  EXPECT_EQ(testing::AnyErrorOf([&] { client.Refine(dir_ / "none.tif", output_, {}); }),
            (dir_ / "none.tif").string() + ": no such input file for the worker");
  EXPECT_HAS(testing::AnyErrorOf([&] { client.Refine(input_, dir_ / "no" / "out.tif", {}); }),
             "the output's folder does not exist");
  RefineParams p;
  p.width = 10;
  EXPECT_THROW(client.Refine(input_, output_, p), Error);
}

TEST(InTreeWorkerCommand, NamesThisExecutable) {
  const std::vector<std::string> argv = InTreeWorkerCommand("classical");
  ASSERT_EQ(argv.size(), 4u);
  EXPECT_EQ(fs::path(argv[0]).filename(), "worker_client_test");
  EXPECT_EQ(argv[3], "classical");
}

TEST(WorkerOptions, CheckNamesTheField) {
  WorkerOptions o;
  EXPECT_HAS(testing::AnyErrorOf([&] { o.Check(); }), "configuration key 'command'");
  o.command = {"w"};
  o.request_timeout_s = 0;
  EXPECT_HAS(testing::AnyErrorOf([&] { o.Check(); }), "'request_timeout_s' must be finite and > 0");
  o.request_timeout_s = 1;
  o.max_restarts = -1;
  EXPECT_HAS(testing::AnyErrorOf([&] { o.Check(); }), "'max_restarts' must be >= 0");
}

}  // namespace
}  // namespace satsplat::worker
