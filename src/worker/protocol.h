#pragma once
// The worker protocol, version 1 (docs/formats.md, "The worker protocol"): JSON lines on the worker's stdin
// (requests) and stdout (the handshake, then one reply per request, in order); images travel as files.
//
//   worker -> {"protocol": "satsplat-worker", "version": 1, "backend": "classical",
//              "capabilities": ["refine", "embed"]}
//   satsplat -> {"id": 1, "op": "refine", "input": "in.tif", "output": "out.tif", "prompt": "...", "seed": 7,
//                "width": 512, "height": 512}
//   worker -> {"id": 1, "ok": true, "output": "out.tif", "seconds": 0.8}
//          or {"id": 1, "ok": false, "error": "in.tif: cannot open"}
//
// This header holds the messages and their JSON form, shared by the client (client.h) and the in-tree server
// (server.h), so that both ends read and write the same fields.

#include <cstdint>
#include <nlohmann/json_fwd.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "util/error.h"

namespace satsplat::worker {

inline constexpr std::string_view kProtocolName = "satsplat-worker";
inline constexpr int kProtocolVersion = 1;

// A line that is not a valid message of this protocol (not JSON, a missing or mistyped field).
class ProtocolError : public Error {
 public:
  explicit ProtocolError(const std::string& message) : Error(message) {}
};

enum class Op { kRefine, kDepth, kEmbed, kShutdown };
std::string_view OpName(Op op);  // "refine", "depth", "embed", "shutdown"
std::optional<Op> ParseOp(std::string_view name);

// What the worker's depth map holds: depth (larger = further from the camera) or disparity (larger = nearer,
// e.g. Depth Anything V2's relative output). satsplat's depth maps are depth (docs/formats.md).
enum class DepthKind { kDepth, kDisparity };
std::string_view DepthKindName(DepthKind kind);  // "depth", "disparity"

// The worker's first line.
struct Handshake {
  std::string protocol{kProtocolName};
  int version = kProtocolVersion;
  std::string backend;
  std::vector<std::string> capabilities;  // op names; "shutdown" is implied
  bool Has(Op op) const;
};

struct Request {
  std::int64_t id = 0;
  Op op = Op::kRefine;
  std::string input, output;  // paths; empty for shutdown
  // refine only:
  std::string prompt;
  std::uint64_t seed = 0;
  // refine and depth: the size of the output image, pixels.
  int width = 0, height = 0;
  // refine, optional: the pseudo view as a JSON object (camera, sun, frame, tile box; docs/formats.md, "The
  // worker protocol"), sent as the field "view" for backends that use the geometry (the oracle); empty: none.
  std::string view;
  // The line the request was parsed from (ParseRequest): fields beyond these, which version 1 allows and a
  // worker that does not know them ignores, are read from it (e.g. an oracle backend's camera). Not sent.
  std::string line;
};

struct Reply {
  std::optional<std::int64_t> id;  // null when the request line had no readable id
  bool ok = false;
  std::string output;                   // ok: the path written (the request's output)
  double seconds = 0.0;                 // ok: the worker's own time for the request
  std::optional<DepthKind> depth_kind;  // ok and op depth: required
  std::string error;                    // not ok: one line
};

// One line each (no newline). The parsers throw ProtocolError naming what is wrong.
std::string ToLine(const Handshake& handshake);
std::string ToLine(const Request& request);
std::string ToLine(const Reply& reply);
Handshake ParseHandshake(const std::string& line);
Request ParseRequest(const std::string& line);
Reply ParseReply(const std::string& line);

// The id of a request line that cannot be parsed in full, when it has a readable integer "id" (so that the
// error reply can name it); nullopt otherwise.
std::optional<std::int64_t> RequestIdOf(const std::string& line);

}  // namespace satsplat::worker
