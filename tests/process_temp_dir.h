#pragma once
// A temporary folder per test process: TMPDIR points at <system temp>/satsplat-test-<pid> while the object lives
// (std::filesystem::temp_directory_path() and every command the test starts write there), and the folder is
// removed with its contents at the end (SATSPLAT_KEEP_TEST_DIRS=1 keeps it for a look). Folders of earlier test
// processes that are gone (killed before their end) are removed at the start.

#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>

namespace satsplat::testing {

class ProcessTempDir {
 public:
  ProcessTempDir() : shared_(std::filesystem::temp_directory_path()) {
    RemoveStale();
    dir_ = shared_ / (std::string(kPrefix) + std::to_string(::getpid()));
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
    std::filesystem::create_directories(dir_);
    ::setenv("TMPDIR", dir_.c_str(), 1);
  }
  ~ProcessTempDir() {
    ::setenv("TMPDIR", shared_.c_str(), 1);
    if (Keep()) return;
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  ProcessTempDir(const ProcessTempDir&) = delete;
  ProcessTempDir& operator=(const ProcessTempDir&) = delete;

  // The system's temporary folder, for caches that outlive a process on purpose.
  const std::filesystem::path& shared() const { return shared_; }

 private:
  static constexpr const char* kPrefix = "satsplat-test-";

  static bool Keep() {
    const char* keep = std::getenv("SATSPLAT_KEEP_TEST_DIRS");
    return keep != nullptr && std::string(keep) == "1";
  }
  // satsplat-test-<pid> folders whose process no longer exists.
  void RemoveStale() const {
    if (Keep()) return;
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(shared_, ec)) {
      const std::string name = e.path().filename().string();
      if (name.rfind(kPrefix, 0) != 0) continue;
      const std::string digits = name.substr(std::string(kPrefix).size());
      if (digits.empty() || digits.find_first_not_of("0123456789") != std::string::npos) continue;
      const pid_t pid = static_cast<pid_t>(std::stol(digits));
      if (::kill(pid, 0) == 0 || errno != ESRCH) continue;  // alive (or not ours to probe): keep
      std::error_code rm;
      std::filesystem::remove_all(e.path(), rm);
    }
  }

  std::filesystem::path shared_, dir_;
};

}  // namespace satsplat::testing
