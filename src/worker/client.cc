#include "worker/client.h"

#include <fmt/ranges.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "io/raster.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/options.h"
#include "worker/files.h"
#include "worker/process.h"

namespace satsplat::worker {
namespace fs = std::filesystem;
namespace {

// Time for a worker whose stdout closed to be reaped, so that the message can say how it ended.
constexpr double kExitReapSeconds = 2.0;
// How much of the worker's log the error messages quote (its last line, at most this many characters).
constexpr std::size_t kLogTailChars = 300;

// A failure of the channel to the worker (crash, garbage, wrong id, timeout): worth a restart.
class TransportFailure : public Error {
 public:
  explicit TransportFailure(const std::string& message) : Error(message) {}
};

// Is `name` an executable file, or (without a '/') one in PATH?
bool CanExecute(const std::string& name) {
  if (name.find('/') != std::string::npos) return ::access(name.c_str(), X_OK) == 0 && !fs::is_directory(name);
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path != nullptr ? path : "");
  for (std::string dir; std::getline(dirs, dir, ':');) {
    const fs::path candidate = fs::path(dir.empty() ? "." : dir) / name;
    std::error_code ec;
    if (::access(candidate.c_str(), X_OK) == 0 && !fs::is_directory(candidate, ec)) return true;
  }
  return false;
}

// Removes the temporary output and any temporary file a killed worker left for it ('.tmp-*<name>').
void RemoveTemporaries(const fs::path& tmp) {
  std::error_code ec;
  fs::remove(tmp, ec);
  const fs::path dir = tmp.parent_path().empty() ? fs::path(".") : tmp.parent_path();
  const std::string suffix = tmp.filename().string();
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() > suffix.size() && name.rfind(".tmp-", 0) == 0 &&
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0) {
      std::error_code ignored;
      fs::remove(it->path(), ignored);
    }
  }
}

std::pair<int, int> RasterSize(const fs::path& path) {
  const io::RasterFile file(path);
  return {file.width(), file.height()};
}

void CheckInputAndOutput(const fs::path& input, const fs::path& output) {
  std::error_code ec;
  if (!fs::is_regular_file(input, ec)) FailFile(input.string(), "no such input file for the worker");
  const fs::path dir = output.parent_path().empty() ? fs::path(".") : output.parent_path();
  if (!fs::is_directory(dir, ec)) FailFile(output.string(), "the output's folder does not exist");
}

}  // namespace

void WorkerOptions::Check() const {
  if (command.empty() || command[0].empty())
    throw OptionError("command", "must name the worker's executable, got an empty command line");
  SATSPLAT_CHECK_OPTION(std::isfinite(start_timeout_s) && start_timeout_s > 0, start_timeout_s,
                        "must be finite and > 0");
  SATSPLAT_CHECK_OPTION(std::isfinite(request_timeout_s) && request_timeout_s > 0, request_timeout_s,
                        "must be finite and > 0");
  SATSPLAT_CHECK_OPTION_GE(max_restarts, 0);
  for (const auto& [name, value] : environment)
    if (name.empty() || name.find('=') != std::string::npos)
      throw OptionError("environment", fmt::format("has an invalid variable name '{}'", name));
}

WorkerClient::WorkerClient(WorkerOptions options) : options_(std::move(options)) {}

WorkerClient::~WorkerClient() {
  try {
    Shutdown();
  } catch (...) {
    // A destructor must not throw; the process is killed and reaped by ~ChildProcess anyway.
  }
}

std::string WorkerClient::Describe() const {
  std::string d = fmt::format("worker '{}'", JoinCommand(options_.command));
  if (!handshake_.backend.empty()) d += fmt::format(" (backend '{}')", handshake_.backend);
  return d;
}

std::string WorkerClient::LogHint() const {
  if (options_.log_path.empty()) return "its messages are on stderr above";
  std::ifstream in(options_.log_path);
  std::string line, last;
  while (std::getline(in, line))
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  if (last.empty()) return fmt::format("its log {} is empty", options_.log_path);
  if (last.size() > kLogTailChars) last = "..." + last.substr(last.size() - kLogTailChars);
  return fmt::format("its log {} ends: {}", options_.log_path, last);
}

void WorkerClient::Start() {
  options_.Check();
  if (child_) return;
  std::error_code ec;
  if (!options_.model_dir.empty() && !fs::is_directory(options_.model_dir, ec))
    FailFile(options_.model_dir, "the worker's model folder does not exist");
  if (!CanExecute(options_.command[0])) {
    if (options_.command[0].find('/') != std::string::npos)
      FailFile(options_.command[0], "the worker's executable does not exist or is not executable");
    Fail("the worker's executable '{}' is not in PATH", options_.command[0]);
  }
  Spawn();
}

void WorkerClient::Spawn() {
  ProcessOptions p;
  p.argv = options_.command;
  if (!options_.model_dir.empty()) {
    p.argv.push_back("--model");
    p.argv.push_back(options_.model_dir);
  }
  p.environment = options_.environment;
  if (!options_.log_path.empty()) {
    p.stderr_path = options_.log_path;
    if (p.stderr_path.has_parent_path()) fs::create_directories(p.stderr_path.parent_path());
  }
  handshake_ = Handshake{};
  auto child = std::make_unique<ChildProcess>(p);

  std::string line;
  const ReadResult r = child->ReadLine(&line, options_.start_timeout_s);
  if (r == ReadResult::kEndOfFile) {
    const std::optional<ExitStatus> status = child->WaitFor(kExitReapSeconds);
    Fail("{} {} before its handshake; {}", Describe(), status ? status->Describe() : "closed its stdout",
         LogHint());
  }
  if (r == ReadResult::kTimeout)
    Fail("{} printed no handshake within {} s (start_timeout_s); {}", Describe(), options_.start_timeout_s,
         LogHint());
  Handshake h;
  try {
    h = ParseHandshake(line);
  } catch (const ProtocolError& e) {
    Fail("{} does not speak the satsplat worker protocol: {}", Describe(), e.what());
  }
  if (h.protocol != kProtocolName)
    Fail("{} speaks protocol '{}', expected '{}'", Describe(), h.protocol, kProtocolName);
  handshake_ = h;
  if (h.version != kProtocolVersion)
    Fail("{} speaks protocol version {}, this satsplat speaks version {}", Describe(), h.version,
         kProtocolVersion);
  for (Op op : options_.required_ops) {
    if (!h.Has(op)) {
      std::string caps;
      for (const std::string& c : h.capabilities) caps += (caps.empty() ? "" : ", ") + c;
      Fail("{} cannot '{}'; its capabilities: {}", Describe(), OpName(op), caps.empty() ? "none" : caps);
    }
  }
  child_ = std::move(child);
  spdlog::info("{} started (pid {}), capabilities: {}", Describe(), child_->pid(),
               fmt::format("{}", fmt::join(h.capabilities, ", ")));
}

WorkerClient::Outcome WorkerClient::Call(Request request,
                                         const std::function<void(const fs::path&, const Reply&)>& validate) {
  if (!child_) Fail("{} is not started: call Start() first", Describe());
  if (!handshake_.Has(request.op)) Fail("{} cannot '{}'", Describe(), OpName(request.op));
  const fs::path output = request.output;
  const fs::path tmp = TemporaryPathFor(output);
  request.output = tmp.string();
  std::string last_failure;
  for (int attempt = 0; attempt <= options_.max_restarts; ++attempt) {
    if (!child_) {
      ++restarts_;
      spdlog::warn("{}: restarting ({} of {}) after: {}", Describe(), attempt, options_.max_restarts,
                   last_failure);
      try {
        Spawn();
      } catch (const Error& e) {
        Fail("{} failed on '{}' of {} and could not be restarted: {} (the failure before: {})", Describe(),
             OpName(request.op), request.input, e.what(), last_failure);
      }
    }
    try {
      request.id = ++next_id_;
      if (!child_->WriteLine(ToLine(request))) throw TransportFailure("it closed its stdin");
      std::string line;
      ReadResult r;
      try {
        r = child_->ReadLine(&line, options_.request_timeout_s);
      } catch (const Error& e) {  // a line over kMaxLineBytes, a failing pipe: the stream is out of step
        throw TransportFailure(e.what());
      }
      if (r == ReadResult::kTimeout)
        throw TransportFailure(
            fmt::format("no reply within {} s (request_timeout_s)", options_.request_timeout_s));
      if (r == ReadResult::kEndOfFile) {
        const std::optional<ExitStatus> status = child_->WaitFor(kExitReapSeconds);
        throw TransportFailure(fmt::format("it {} during the request; {}",
                                           status ? status->Describe() : "closed its stdout", LogHint()));
      }
      Reply reply;
      try {
        reply = ParseReply(line);
      } catch (const ProtocolError& e) {
        throw TransportFailure(e.what());
      }
      if (reply.id != request.id)
        throw TransportFailure(fmt::format("it answered id {} to request {}",
                                           reply.id ? std::to_string(*reply.id) : "null", request.id));
      if (!reply.ok) {
        RemoveTemporaries(tmp);
        Fail("{} could not '{}' {}: {}", Describe(), OpName(request.op), request.input, reply.error);
      }
      if (reply.output != request.output)
        throw TransportFailure(fmt::format("it wrote '{}', asked for '{}'", reply.output, request.output));
      try {
        validate(tmp, reply);
      } catch (const FileError& e) {  // about the temporary file, which is removed: name the output instead
        RemoveTemporaries(tmp);
        Fail("{} returned an invalid output for '{}' of {}: {}: {}", Describe(), OpName(request.op), request.input,
             output.string(), e.problem());
      } catch (const Error& e) {
        RemoveTemporaries(tmp);
        Fail("{} returned an invalid output for '{}' of {}: {}", Describe(), OpName(request.op), request.input,
             e.what());
      }
      std::error_code ec;
      fs::rename(tmp, output, ec);
      if (ec) {
        RemoveTemporaries(tmp);
        FailFile(output.string(), "cannot rename the worker's output into place: {}", ec.message());
      }
      return {reply, CallInfo{reply.seconds, attempt + 1}};
    } catch (const TransportFailure& e) {
      last_failure = e.what();
      child_->Kill();
      child_.reset();
      RemoveTemporaries(tmp);
    } catch (...) {
      RemoveTemporaries(tmp);
      throw;
    }
  }
  Fail("{} failed on '{}' of {} after {} attempt(s): {}", Describe(), OpName(request.op), request.input,
       options_.max_restarts + 1, last_failure);
}

CallInfo WorkerClient::Refine(const fs::path& input, const fs::path& output, const RefineParams& params) {
  CheckInputAndOutput(input, output);
  SATSPLAT_CHECK(params.width >= 0 && params.height >= 0 && (params.width > 0) == (params.height > 0),
                 "refine size must be both 0 (the input's) or both positive, got {}x{}", params.width,
                 params.height);
  Request r;
  r.op = Op::kRefine;
  r.input = input.string();
  r.output = output.string();
  r.prompt = params.prompt;
  r.seed = params.seed;
  r.view = params.view;
  std::tie(r.width, r.height) = params.width > 0 ? std::pair{params.width, params.height} : RasterSize(input);
  const int w = r.width, h = r.height;
  return Call(r,
              [&](const fs::path& tmp, const Reply&) { ValidateImage(tmp, kRgbBands, w, h, /*unit_range=*/true); })
      .info;
}

DepthResult WorkerClient::Depth(const fs::path& input, const fs::path& output, const DepthParams& params) {
  CheckInputAndOutput(input, output);
  SATSPLAT_CHECK(params.width >= 0 && params.height >= 0 && (params.width > 0) == (params.height > 0),
                 "depth size must be both 0 (the input's) or both positive, got {}x{}", params.width,
                 params.height);
  Request r;
  r.op = Op::kDepth;
  r.input = input.string();
  r.output = output.string();
  std::tie(r.width, r.height) = params.width > 0 ? std::pair{params.width, params.height} : RasterSize(input);
  const int w = r.width, h = r.height;
  const Outcome o = Call(r, [&](const fs::path& tmp, const Reply& reply) {
    if (!reply.depth_kind) Fail("the reply has no 'depth_kind' (depth or disparity)");
    ValidateImage(tmp, kDepthBands, w, h, /*unit_range=*/false);
  });
  return {*o.reply.depth_kind, o.info};
}

EmbedResult WorkerClient::Embed(const fs::path& input, const fs::path& output) {
  CheckInputAndOutput(input, output);
  Request r;
  r.op = Op::kEmbed;
  r.input = input.string();
  r.output = output.string();
  std::vector<float> features;
  const Outcome o = Call(r, [&](const fs::path& tmp, const Reply&) { features = ReadNpy(tmp); });
  return {std::move(features), o.info};
}

void WorkerClient::Shutdown() {
  if (!child_) return;
  std::unique_ptr<ChildProcess> child = std::move(child_);
  Request r;
  r.op = Op::kShutdown;
  r.id = ++next_id_;
  if (child->WriteLine(ToLine(r))) {
    std::string line;
    child->ReadLine(&line, kDefaultShutdownSeconds);
  }
  child->CloseStdin();
  if (!child->WaitFor(kDefaultShutdownSeconds)) child->Kill();
}

std::vector<std::string> InTreeWorkerCommand(const std::string& backend) {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) Fail("cannot find the running executable (/proc/self/exe): {}", ec.message());
  return {self.string(), "worker", "--backend", backend};
}

std::vector<std::pair<std::string, std::string>> CudaVisibleDevices(int device, const char* ours) {
  if (device < 0) return {};
  if (ours == nullptr || std::string(ours).empty()) return {{"CUDA_VISIBLE_DEVICES", std::to_string(device)}};
  std::vector<std::string> listed;
  std::stringstream ss(ours);
  for (std::string item; std::getline(ss, item, ',');) {
    const std::size_t first = item.find_first_not_of(" \t"), last = item.find_last_not_of(" \t");
    listed.push_back(first == std::string::npos ? "" : item.substr(first, last - first + 1));
  }
  if (device >= static_cast<int>(listed.size()))
    Fail("GPU {} is past the end of CUDA_VISIBLE_DEVICES={} ({} devices)", device, ours, listed.size());
  return {{"CUDA_VISIBLE_DEVICES", listed[device]}};
}

}  // namespace satsplat::worker
