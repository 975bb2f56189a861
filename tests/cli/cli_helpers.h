#pragma once
// Runs the satsplat executable in a shell and captures its exit status, stdout and stderr.

#include <cstdlib>
#include <filesystem>
#include <string>
#include <sys/wait.h>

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
  const fs::path out = dir / ("out" + std::to_string(counter) + ".txt");
  const fs::path err = dir / ("err" + std::to_string(counter++) + ".txt");
  const std::string cmd = std::string(SATSPLAT_EXE) + " " + args + " > " + out.string() + " 2> " + err.string();
  const int raw = std::system(cmd.c_str());
  CommandResult r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  r.out = ReadTextFile(out);
  r.err = ReadTextFile(err);
  return r;
}

}  // namespace satsplat::testing
