#include "worker/server.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>
#include <istream>
#include <ostream>
#include <string>

#include "util/error.h"
#include "util/timer.h"
#include "worker/files.h"

namespace satsplat::worker {
namespace {

void CheckSize(const Request& request) {
  if (request.width <= 0 || request.height <= 0)
    Fail("'{}' needs a positive width and height, got {}x{}", OpName(request.op), request.width, request.height);
}

Reply Run(Backend& backend, const Request& request) {
  Timer timer;
  Reply reply;
  reply.id = request.id;
  if (request.op != Op::kShutdown && !HandshakeOf(backend).Has(request.op))
    Fail("backend '{}' cannot '{}'", backend.name(), OpName(request.op));
  if (request.output.empty()) Fail("the request has an empty output path");
  const io::Image input = ReadInputImage(request.input);
  switch (request.op) {
    case Op::kRefine: {
      CheckSize(request);
      const io::Image refined = backend.Refine(input, request);
      SATSPLAT_CHECK(refined.bands == kRgbBands, "backend '{}' refined to {} bands", backend.name(),
                     refined.bands);
      io::Image out = ResizeImage(refined, request.width, request.height);
      for (float& v : out.data) v = std::clamp(v, 0.f, 1.f);  // resampling keeps the range; rounding may not
      WriteImage(request.output, out);
      break;
    }
    case Op::kDepth: {
      CheckSize(request);
      const io::Image depth = backend.Depth(input, request);
      SATSPLAT_CHECK(depth.bands == kDepthBands, "backend '{}' gave {} depth bands", backend.name(), depth.bands);
      WriteImage(request.output, ResizeImage(depth, request.width, request.height));
      reply.depth_kind = backend.depth_kind();
      break;
    }
    case Op::kEmbed:
      WriteNpy(request.output, backend.Embed(input, request));
      break;
    case Op::kShutdown:
      break;
  }
  reply.ok = true;
  reply.output = request.output;
  reply.seconds = timer.Seconds();
  return reply;
}

}  // namespace

Handshake HandshakeOf(const Backend& backend) {
  Handshake h;
  h.backend = backend.name();
  for (Op op : backend.capabilities()) h.capabilities.emplace_back(OpName(op));
  return h;
}

Reply Answer(Backend& backend, const Request& request) {
  try {
    return Run(backend, request);
  } catch (const std::exception& e) {
    Reply reply;
    reply.id = request.id;
    reply.ok = false;
    reply.error = e.what();
    return reply;
  }
}

int Serve(Backend& backend, std::istream& in, std::ostream& out) {
  // The GPU the worker was given (the rank's, TileJobOptions::gpu_device), for its log.
  const char* gpus = std::getenv("CUDA_VISIBLE_DEVICES");
  spdlog::info("worker: backend {}, CUDA_VISIBLE_DEVICES={}", backend.name(), gpus ? gpus : "(unset)");
  out << ToLine(HandshakeOf(backend)) << '\n' << std::flush;
  for (std::string line; std::getline(in, line);) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    Reply reply;
    bool stop = false;
    try {
      const Request request = ParseRequest(line);
      if (request.op == Op::kShutdown) {
        reply.id = request.id;
        reply.ok = true;
        stop = true;
      } else {
        reply = Answer(backend, request);
      }
    } catch (const ProtocolError& e) {
      reply.id = RequestIdOf(line);
      reply.ok = false;
      reply.error = e.what();
    }
    if (reply.ok) {
      spdlog::info("worker: {} done in {:.3f} s", reply.output.empty() ? std::string("shutdown") : reply.output,
                   reply.seconds);
    } else {
      spdlog::warn("worker: request failed: {}", reply.error);
    }
    out << ToLine(reply) << '\n' << std::flush;
    if (!out) return 1;
    if (stop) break;
  }
  return 0;
}

}  // namespace satsplat::worker
