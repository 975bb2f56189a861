// A misbehaving model worker for the protocol tests (tests/worker/client_test.cc): fake_worker MODE [STATE].
// good          speaks the protocol: refine copies the input's RGB, depth is the input's first band, embed the
//               band means; depth_kind "disparity"
// backend-env   good, with the backend named after $CUDA_VISIBLE_DEVICES ("env:<value>")
// crash         on a request writes half an output (and a temporary file of its own), then aborts
// crash-once    crash on the first request of all runs that share the STATE file, good afterwards
// crash-then-exit  crash on the first request of all runs that share the STATE file, exit-at-start afterwards
// garbage       answers a request with a line that is not JSON
// wrong-id      answers a request with another id
// wrong-size    writes the output at half the requested size
// nan           writes a refine output with a NaN
// error-reply   answers ok = false
// hang          never answers a request
// silent        never prints its handshake
// exit-at-start prints a message on stderr and exits with status 3 before its handshake
// wrong-version says it speaks protocol version 2
// not-protocol  prints a handshake of another protocol

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>

#include "util/logging.h"
#include "worker/files.h"
#include "worker/protocol.h"
#include "worker/server.h"

namespace {

using namespace satsplat::worker;
namespace fs = std::filesystem;

constexpr auto kHangFor = std::chrono::hours(1);

class GoodBackend : public Backend {
 public:
  explicit GoodBackend(std::string name) : name_(std::move(name)) {}
  std::string name() const override { return name_; }
  std::vector<Op> capabilities() const override { return {Op::kRefine, Op::kDepth, Op::kEmbed}; }
  satsplat::io::Image Refine(const satsplat::io::Image& input, const Request&) override {
    satsplat::io::Image out(input.width, input.height, kRgbBands);
    std::copy(input.data.begin(), input.data.begin() + static_cast<std::ptrdiff_t>(out.data.size()),
              out.data.begin());
    return out;
  }
  satsplat::io::Image Depth(const satsplat::io::Image& input, const Request&) override {
    satsplat::io::Image out(input.width, input.height, 1);
    std::copy(input.plane(0), input.plane(0) + out.data.size(), out.data.begin());
    return out;
  }
  DepthKind depth_kind() const override { return DepthKind::kDisparity; }
  std::vector<float> Embed(const satsplat::io::Image& input, const Request&) override {
    std::vector<float> means(static_cast<std::size_t>(input.bands), 0.f);
    for (int b = 0; b < input.bands; ++b) {
      double sum = 0;
      for (std::size_t i = 0; i < static_cast<std::size_t>(input.width) * input.height; ++i)
        sum += input.plane(b)[i];
      means[static_cast<std::size_t>(b)] = static_cast<float>(sum / (input.width * input.height));
    }
    return means;
  }

 private:
  std::string name_;
};

void Say(const std::string& line) { std::cout << line << '\n' << std::flush; }

void SayHandshake(int version = kProtocolVersion, const std::string& protocol = std::string(kProtocolName)) {
  Handshake h;
  h.protocol = protocol;
  h.version = version;
  h.backend = "fake";
  h.capabilities = {"refine", "depth", "embed"};
  Say(ToLine(h));
}

void Reply(const Request& request) {
  satsplat::worker::Reply r;
  r.id = request.id;
  r.ok = true;
  r.output = request.output;
  r.seconds = 0.01;
  if (request.op == Op::kDepth) r.depth_kind = DepthKind::kDisparity;
  Say(ToLine(r));
}

[[noreturn]] void Crash(const Request& request) {
  // Half an output under the name satsplat asked for, and a temporary file of the worker's own.
  std::ofstream(request.output) << "II*\0 half a TIFF";
  const fs::path out(request.output);
  std::ofstream(out.parent_path() / (".tmp-" + std::to_string(::getpid()) + "-0-" + out.filename().string()))
      << "partial";
  std::abort();
}

int Misbehave(const std::string& mode) {
  for (std::string line; std::getline(std::cin, line);) {
    const Request request = ParseRequest(line);
    if (request.op == Op::kShutdown) {
      Reply(request);
      return 0;
    }
    if (mode == "crash") Crash(request);
    if (mode == "garbage") Say("Loading pipeline components...: 100%|##########| 7/7");
    if (mode == "wrong-id") {
      Request other = request;
      other.id = request.id + 100;
      Reply(other);
    }
    if (mode == "hang") std::this_thread::sleep_for(kHangFor);
    if (mode == "error-reply") {
      satsplat::worker::Reply r;
      r.id = request.id;
      r.error = "CUDA out of memory (fake)";
      Say(ToLine(r));
    }
    if (mode == "wrong-size" || mode == "nan") {
      const satsplat::io::Image input = ReadInputImage(request.input);
      satsplat::io::Image out(mode == "nan" ? request.width : request.width / 2,
                              mode == "nan" ? request.height : request.height / 2,
                              request.op == Op::kDepth ? 1 : kRgbBands, 0.5f);
      if (mode == "nan") out.data[out.data.size() / 2] = std::numeric_limits<float>::quiet_NaN();
      WriteImage(request.output, out);
      Reply(request);
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  satsplat::SetupLogging(satsplat::LogLevel::kWarn);  // stderr: stdout carries the protocol only
  std::string mode = argc > 1 ? argv[1] : "good";
  const fs::path state = argc > 2 ? argv[2] : "fake_worker_state";
  if (mode == "crash-then-exit") mode = fs::exists(state) ? "exit-at-start" : "crash-once";
  if (mode == "exit-at-start") {
    std::fprintf(stderr, "fake worker: cannot load the model (fake)\n");
    return 3;
  }
  if (mode == "silent") {
    std::this_thread::sleep_for(kHangFor);
    return 0;
  }
  if (mode == "wrong-version") SayHandshake(2);
  if (mode == "not-protocol") SayHandshake(1, "other-protocol");
  if (mode == "wrong-version" || mode == "not-protocol") return 0;
  if (mode == "crash-once") {
    if (!fs::exists(state)) {
      std::ofstream(state) << "crashed once\n";
      SayHandshake();
      return Misbehave("crash");
    }
  }
  if (mode == "good" || mode == "crash-once" || mode == "backend-env") {
    const char* env = std::getenv("CUDA_VISIBLE_DEVICES");
    GoodBackend backend(mode == "backend-env" ? "env:" + std::string(env ? env : "(unset)") : "fake");
    return Serve(backend, std::cin, std::cout);
  }
  SayHandshake();
  return Misbehave(mode);
}
