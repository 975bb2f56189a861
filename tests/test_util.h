#pragma once
// Helpers shared by the test suites.

#include <filesystem>
#include <string>
#include <utility>

#include "util/error.h"

namespace satsplat::testing {

// An empty scratch folder <tmp>/satsplat_<suite>_<name>, made afresh.
inline std::filesystem::path FreshDir(const std::string& suite, const std::string& name) {
  const std::filesystem::path d = std::filesystem::temp_directory_path() / ("satsplat_" + suite + "_" + name);
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// The message of the exception of type E that fn throws, or `none`.
template <typename E, typename Fn>
std::string MessageOf(Fn&& fn, const char* none) {
  try {
    fn();
  } catch (const E& e) {
    return e.what();
  }
  return none;
}

// The message of the FileError that fn throws, or "(no FileError)".
template <typename Fn>
std::string FileErrorOf(Fn&& fn) {
  return MessageOf<FileError>(std::forward<Fn>(fn), "(no FileError)");
}

// The message of the satsplat::Error (FileError included) that fn throws, or "(no Error)".
template <typename Fn>
std::string AnyErrorOf(Fn&& fn) {
  return MessageOf<Error>(std::forward<Fn>(fn), "(no Error)");
}

}  // namespace satsplat::testing
