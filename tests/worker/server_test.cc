#include "worker/server.h"

#include <gtest/gtest.h>

#include <sstream>

#include "test_util.h"
#include "worker/files.h"

namespace satsplat::worker {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

TEST(WorkerServer, PrintsTheHandshakeAnswersInOrderAndStopsAtShutdown) {
  const fs::path dir = testing::FreshDir("worker", "serve");
  WriteImage(dir / "in.tif", io::Image(10, 8, 3, 0.25f));
  auto backend = BuiltinBackends().Make("classical", {});
  Request refine;
  refine.id = 1;
  refine.input = (dir / "in.tif").string();
  refine.output = (dir / "out.tif").string();
  refine.width = 5;
  refine.height = 4;
  Request depth = refine;
  depth.id = 2;
  depth.op = Op::kDepth;
  Request embed = refine;
  embed.id = 3;
  embed.op = Op::kEmbed;
  embed.output = (dir / "e.npy").string();
  Request shutdown;
  shutdown.id = 4;
  shutdown.op = Op::kShutdown;
  std::istringstream in(ToLine(refine) + "\n\n" + R"({"id": 9, "op": "paint"})" + "\nnot json\n" + ToLine(depth) +
                        "\n" + ToLine(embed) + "\n" + ToLine(shutdown) + "\n" + ToLine(refine) + "\n");
  std::ostringstream out;
  EXPECT_EQ(Serve(*backend, in, out), 0);
  const std::vector<std::string> lines = Lines(out.str());
  ASSERT_EQ(lines.size(), 7u) << out.str();  // handshake + 6 replies; nothing after shutdown
  const Handshake h = ParseHandshake(lines[0]);
  EXPECT_EQ(h.backend, "classical");
  EXPECT_EQ(h.capabilities, (std::vector<std::string>{"refine", "embed"}));

  const Reply r1 = ParseReply(lines[1]);
  EXPECT_TRUE(r1.ok) << r1.error;
  EXPECT_EQ(r1.id, 1);
  EXPECT_EQ(r1.output, refine.output);
  EXPECT_NO_THROW(ValidateImage(refine.output, 3, 5, 4, true));

  const Reply bad_op = ParseReply(lines[2]);
  EXPECT_FALSE(bad_op.ok);
  EXPECT_EQ(bad_op.id, 9);
  EXPECT_NE(bad_op.error.find("unknown op 'paint'"), std::string::npos);
  const Reply not_json = ParseReply(lines[3]);
  EXPECT_FALSE(not_json.ok);
  EXPECT_FALSE(not_json.id.has_value());

  const Reply r2 = ParseReply(lines[4]);
  EXPECT_FALSE(r2.ok);
  EXPECT_EQ(r2.error, "backend 'classical' cannot 'depth'");
  const Reply r3 = ParseReply(lines[5]);
  EXPECT_TRUE(r3.ok) << r3.error;
  EXPECT_EQ(ReadNpy(embed.output).size(), std::size_t(kClassicalEmbedGrid * kClassicalEmbedGrid * 3 * 2));
  const Reply r4 = ParseReply(lines[6]);
  EXPECT_TRUE(r4.ok);
  EXPECT_EQ(r4.id, 4);
}

TEST(WorkerServer, EndOfInputEndsTheLoopCleanly) {
  auto backend = BuiltinBackends().Make("identity", {});
  std::istringstream in("");
  std::ostringstream out;
  EXPECT_EQ(Serve(*backend, in, out), 0);
  const std::vector<std::string> lines = Lines(out.str());
  ASSERT_EQ(lines.size(), 1u);
  EXPECT_EQ(lines[0],
            R"({"protocol":"satsplat-worker","version":1,"backend":"identity","capabilities":["refine"]})");
}

TEST(WorkerServer, AnUnreadableInputIsAnErrorReplyAndNothingIsWritten) {
  const fs::path dir = testing::FreshDir("worker", "serve_bad");
  auto backend = BuiltinBackends().Make("identity", {});
  Request r;
  r.id = 5;
  r.input = (dir / "missing.tif").string();
  r.output = (dir / "out.tif").string();
  r.width = r.height = 4;
  const Reply reply = Answer(*backend, r);
  EXPECT_FALSE(reply.ok);
  EXPECT_EQ(reply.id, 5);
  EXPECT_NE(reply.error.find("missing.tif"), std::string::npos) << reply.error;
  EXPECT_TRUE(fs::is_empty(dir));
}

}  // namespace
}  // namespace satsplat::worker
