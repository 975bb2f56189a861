#pragma once
// The client of a model worker (docs/formats.md, "The worker protocol"): starts the worker (process.h), checks
// its handshake, sends one request at a time and validates what comes back. A stage holds one WorkerClient per
// rank, calls Start() before any long work (so that a worker that cannot start, speaks another protocol, lacks
// a capability or has no model folder is an error at once, not after hours), then Refine() per pseudo view,
// Depth() per image or Embed() per image.
//
// Outputs: satsplat asks the worker to write a temporary name beside the output (which the worker writes
// atomically, temporary name and rename), validates it, and renames it to the output. Whatever fails, nothing
// is left under the output name, nor the temporary files. Failures:
// - the worker crashes, prints something that is not a reply, answers another id, or exceeds the request
//   timeout: it is killed, restarted and the request sent again, up to max_restarts times per request; then
//   satsplat::Error naming the worker, the op, the input and the last failure;
// - the worker answers ok = false (it could not do this request): satsplat::Error with its message, no restart
//   (the worker is healthy; the same request would fail again);
// - the output is invalid (missing, wrong size or band count, not finite, outside [0, 1] for refine):
//   satsplat::Error naming the output and the problem, no restart (a deterministic worker repeats itself).
// Not thread-safe: one client per thread.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "worker/protocol.h"

namespace satsplat::worker {

class ChildProcess;

// Time for the worker to load its model and print its handshake (a 4B-parameter diffusion model from a local
// folder takes about a minute on a loaded node).
inline constexpr double kDefaultStartTimeoutSeconds = 600.0;
// Time for one request (a FLUX.2 [klein] refine of a 1024^2 view takes seconds on a GPU, minutes on a CPU).
inline constexpr double kDefaultRequestTimeoutSeconds = 600.0;
// The longest per-request timeout a configuration may set (a day; satsplat's bound on a typo).
inline constexpr double kMaxRequestTimeoutSeconds = 86400.0;
// Restarts per request after a crash, garbage or a timeout.
inline constexpr int kDefaultMaxRestarts = 2;
// Time for the worker to answer "shutdown" and exit before it is killed.
inline constexpr double kDefaultShutdownSeconds = 10.0;

struct WorkerOptions {
  // The worker's command line, e.g. {"satsplat", "worker", "--backend", "classical"}.
  std::vector<std::string> command;
  // The worker's model folder: must exist at Start(); passed as `--model DIR` after the command. Empty: none.
  std::string model_dir;
  double start_timeout_s = kDefaultStartTimeoutSeconds;
  double request_timeout_s = kDefaultRequestTimeoutSeconds;
  int max_restarts = kDefaultMaxRestarts;
  // Set in the worker's environment, e.g. CudaVisibleDevices(device) for the rank's GPU.
  std::vector<std::pair<std::string, std::string>> environment;
  // The worker's stderr is appended to this file (its folder is created); empty: the worker writes to ours.
  std::string log_path;
  // Ops the caller will use: Start() fails when the worker lacks one of them.
  std::vector<Op> required_ops;

  // Throws OptionError naming the field.
  void Check() const;
};

struct RefineParams {
  std::string prompt;
  std::uint64_t seed = 0;
  // Size of the refined image; 0 and 0: the input's size.
  int width = 0, height = 0;
  // The pseudo view as a JSON object (Request::view); empty: not sent.
  std::string view;
};

struct DepthParams {
  int width = 0, height = 0;  // 0 and 0: the input's size
};

// What every op returns besides its output file.
struct CallInfo {
  double worker_seconds = 0.0;  // the worker's own time for the request (its reply's "seconds")
  int attempts = 1;             // 1 + the restarts the request needed
};

struct DepthResult {
  DepthKind kind = DepthKind::kDepth;  // what the map holds (larger = further for kDepth)
  CallInfo info;
};

struct EmbedResult {
  std::vector<float> features;
  CallInfo info;
};

class WorkerClient {
 public:
  explicit WorkerClient(WorkerOptions options);
  ~WorkerClient();  // Shutdown(), errors swallowed
  WorkerClient(const WorkerClient&) = delete;
  WorkerClient& operator=(const WorkerClient&) = delete;

  // Starts the worker and checks its handshake; throws satsplat::Error at once when the executable or the
  // model folder does not exist, the worker exits or stays silent before its handshake, speaks another
  // protocol or version, or lacks one of options.required_ops.
  void Start();
  bool running() const { return child_ != nullptr; }
  // The handshake of the running worker (after Start()).
  const Handshake& handshake() const { return handshake_; }
  const WorkerOptions& options() const { return options_; }
  // Restarts so far, over all requests.
  int restarts() const { return restarts_; }

  // input: a protocol input (docs/formats.md); output: the refined 3-band Float32 TIFF in [0, 1].
  CallInfo Refine(const std::filesystem::path& input, const std::filesystem::path& output,
                  const RefineParams& params);
  // output: a 1-band Float32 TIFF.
  DepthResult Depth(const std::filesystem::path& input, const std::filesystem::path& output,
                    const DepthParams& params = {});
  // output: a .npy float32 vector, also returned.
  EmbedResult Embed(const std::filesystem::path& input, const std::filesystem::path& output);

  // Asks the worker to exit (shutdown request, end of its stdin), kills it after kDefaultShutdownSeconds.
  void Shutdown();

 private:
  struct Outcome {
    Reply reply;
    CallInfo info;
  };
  // Sends `request` (its output replaced by a temporary name), with restarts; validate(tmp, reply) checks the
  // output before it is renamed to request.output.
  Outcome Call(Request request, const std::function<void(const std::filesystem::path&, const Reply&)>& validate);
  void Spawn();                  // starts the process and reads its handshake
  std::string Describe() const;  // "worker 'cmd' (backend 'b')"
  std::string LogHint() const;   // where the worker's messages are, and the last one

  WorkerOptions options_;
  std::unique_ptr<ChildProcess> child_;
  Handshake handshake_;
  std::int64_t next_id_ = 0;
  int restarts_ = 0;
};

// The in-tree worker of the running executable: {<this executable>, "worker", "--backend", backend}, the
// executable read from /proc/self/exe. Right inside `satsplat` (the default worker of a stage); a test binary
// names SATSPLAT_EXE instead.
std::vector<std::string> InTreeWorkerCommand(const std::string& backend);

// CUDA_VISIBLE_DEVICES for a worker that is to use `device`, numbered as this process sees its devices (the
// rank's binding, cluster/run/gpu_binding.h): when our own CUDA_VISIBLE_DEVICES (`ours`, null when unset)
// lists devices, the worker gets the device-th entry of that list, otherwise the number itself. device < 0
// (a CPU rank): no variable, the worker inherits ours. Throws Error when device is past the end of our list.
std::vector<std::pair<std::string, std::string>> CudaVisibleDevices(int device, const char* ours);

}  // namespace satsplat::worker
