#pragma once
// The model-worker options the commands that start a worker themselves share (`satsplat depth`, `satsplat eval
// images --embed-worker`): the command line split as a shell would, the model folder, the log, the timeout, the
// op it must offer and the GPU it gets (docs/formats.md, "The worker protocol").

#include <cstdlib>
#include <string>

#include "util/error.h"
#include "worker/client.h"
#include "worker/process.h"

namespace satsplat::cli {

// `flag` names the option in the error for an empty command line.
inline worker::WorkerOptions CommandWorkerOptions(const std::string& command, const std::string& flag,
                                                  const std::string& model, const std::string& log,
                                                  double request_timeout_s, worker::Op op, int gpu) {
  worker::WorkerOptions options;
  options.command = worker::SplitCommand(command);
  if (options.command.empty()) Fail("{} is an empty command line", flag);
  options.model_dir = model;
  options.log_path = log;
  options.request_timeout_s = request_timeout_s;
  options.required_ops = {op};
  options.environment = worker::CudaVisibleDevices(gpu, std::getenv("CUDA_VISIBLE_DEVICES"));
  options.Check();
  return options;
}

}  // namespace satsplat::cli
