#pragma once
// Errors and checks. At API boundaries a failed check throws satsplat::Error whose message is one line naming
// the file (when there is one) and the problem; the executable prints it and exits non-zero.

#include <fmt/format.h>

#include <stdexcept>
#include <string>

namespace satsplat {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// A problem with one input file: the message is "<path>: <problem>".
class FileError : public Error {
 public:
  FileError(std::string path, const std::string& problem)
      : Error(path + ": " + problem), path_(std::move(path)), problem_(problem) {}
  const std::string& path() const { return path_; }
  const std::string& problem() const { return problem_; }

 private:
  std::string path_;
  std::string problem_;
};

template <typename... Args>
[[noreturn]] void Fail(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

template <typename... Args>
[[noreturn]] void FailFile(const std::string& path, fmt::format_string<Args...> format, Args&&... args) {
  throw FileError(path, fmt::format(format, std::forward<Args>(args)...));
}

}  // namespace satsplat

// Throws satsplat::Error with the condition and a formatted explanation.
#define SATSPLAT_CHECK(cond, ...)                                                                  \
  do {                                                                                            \
    if (!(cond)) {                                                                                \
      throw ::satsplat::Error(std::string("check failed: " #cond ": ") + ::fmt::format(__VA_ARGS__)); \
    }                                                                                             \
  } while (false)
