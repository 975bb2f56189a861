#pragma once
// Runs the satsplat executable in a shell and captures its exit status, stdout and stderr.

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "util/atomic_file.h"

namespace satsplat::testing {

struct CommandResult {
  int status = -1;
  std::string out, err;
};

inline CommandResult RunSatsplat(const std::string& args) {
  namespace fs = std::filesystem;
  static int counter = 0;
  const fs::path dir = fs::temp_directory_path() / "satsplat_cli_runs";
  fs::create_directories(dir);
  // Named by process and call: ctest runs the tests of a binary in parallel processes.
  const std::string tag = std::to_string(::getpid()) + "_" + std::to_string(counter++);
  const fs::path out = dir / ("out" + tag + ".txt");
  const fs::path err = dir / ("err" + tag + ".txt");
  const std::string cmd = std::string(SATSPLAT_EXE) + " " + args + " > " + out.string() + " 2> " + err.string();
  const int raw = std::system(cmd.c_str());
  CommandResult r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  r.out = ReadTextFile(out);
  r.err = ReadTextFile(err);
  return r;
}

}  // namespace satsplat::testing
