#include "worker/protocol.h"

#include <gtest/gtest.h>

namespace satsplat::worker {
namespace {

TEST(Protocol, HandshakeRoundTrip) {
  Handshake h;
  h.backend = "classical";
  h.capabilities = {"refine", "embed"};
  const Handshake back = ParseHandshake(ToLine(h));
  EXPECT_EQ(back.protocol, "satsplat-worker");
  EXPECT_EQ(back.version, kProtocolVersion);
  EXPECT_EQ(back.backend, "classical");
  EXPECT_TRUE(back.Has(Op::kRefine));
  EXPECT_TRUE(back.Has(Op::kEmbed));
  EXPECT_FALSE(back.Has(Op::kDepth));
  EXPECT_TRUE(back.Has(Op::kShutdown));
}

TEST(Protocol, RequestRoundTripKeepsEveryField) {
  Request r;
  r.id = 42;
  r.op = Op::kRefine;
  r.input = "views/v001.tif";
  r.output = "refined/v001.tif";
  r.prompt = "a satellite image, \"sharp\"";
  r.seed = 18446744073709551615ull;
  r.width = 1024;
  r.height = 768;
  const Request back = ParseRequest(ToLine(r));
  EXPECT_EQ(back.id, 42);
  EXPECT_EQ(back.op, Op::kRefine);
  EXPECT_EQ(back.input, r.input);
  EXPECT_EQ(back.output, r.output);
  EXPECT_EQ(back.prompt, r.prompt);
  EXPECT_EQ(back.seed, r.seed);
  EXPECT_EQ(back.width, 1024);
  EXPECT_EQ(back.height, 768);
  EXPECT_EQ(back.line, ToLine(r));
}

TEST(Protocol, UnknownRequestFieldsAreKeptInTheLineAndIgnored) {
  const Request r =
      ParseRequest(R"({"id": 3, "op": "depth", "input": "a.tif", "output": "b.tif", "camera": [1, 2]})");
  EXPECT_EQ(r.op, Op::kDepth);
  EXPECT_NE(r.line.find("camera"), std::string::npos);
}

TEST(Protocol, ReplyRoundTrip) {
  Reply ok;
  ok.id = 7;
  ok.ok = true;
  ok.output = "d.tif";
  ok.seconds = 1.5;
  ok.depth_kind = DepthKind::kDisparity;
  const Reply back = ParseReply(ToLine(ok));
  EXPECT_EQ(back.id, 7);
  EXPECT_TRUE(back.ok);
  EXPECT_EQ(back.output, "d.tif");
  EXPECT_DOUBLE_EQ(back.seconds, 1.5);
  EXPECT_EQ(back.depth_kind, DepthKind::kDisparity);

  Reply failed;
  failed.id = std::nullopt;
  failed.error = "no such file";
  const Reply fback = ParseReply(ToLine(failed));
  EXPECT_FALSE(fback.id.has_value());
  EXPECT_FALSE(fback.ok);
  EXPECT_EQ(fback.error, "no such file");
}

TEST(Protocol, MalformedLinesAreProtocolErrorsThatQuoteTheLine) {
  try {
    ParseReply("Loading checkpoint shards: 100%");
    FAIL() << "no error";
  } catch (const ProtocolError& e) {
    EXPECT_NE(std::string(e.what()).find("is not JSON: 'Loading checkpoint shards"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(ParseReply("[1, 2]"), ProtocolError);
  EXPECT_THROW(ParseReply(R"({"id": 1})"), ProtocolError);                  // no "ok"
  EXPECT_THROW(ParseReply(R"({"id": "one", "ok": true})"), ProtocolError);  // mistyped id
  EXPECT_THROW(ParseReply(R"({"id": 1, "ok": true, "depth_kind": "height"})"), ProtocolError);
  EXPECT_THROW(ParseHandshake(R"({"protocol": "satsplat-worker", "version": 1})"), ProtocolError);
  EXPECT_THROW(ParseRequest(R"({"id": 1, "op": "paint", "input": "a", "output": "b"})"), ProtocolError);
  EXPECT_THROW(ParseRequest(R"({"id": 1, "op": "refine", "input": "a"})"), ProtocolError);
  EXPECT_THROW(ParseRequest(R"({"id": 1, "op": "refine", "input": "a", "output": "b", "width": -1})"),
               ProtocolError);
}

TEST(Protocol, RequestIdOfAnIncompleteRequest) {
  EXPECT_EQ(RequestIdOf(R"({"id": 9, "op": "paint"})"), 9);
  EXPECT_FALSE(RequestIdOf("not json").has_value());
  EXPECT_FALSE(RequestIdOf(R"({"op": "refine"})").has_value());
}

}  // namespace
}  // namespace satsplat::worker
