#pragma once
// One fuzz target per reader of untrusted input (docs/reliability.md, "Fuzzing"). Each target file defines the
// libFuzzer entry point and the seed inputs it starts from:
//
//   FuzzRead(bytes): feeds the bytes to the reader. A reader may refuse the input only with satsplat::Error (one
//     clear message naming the file and the problem); any other exception, a crash, a hang or a sanitizer report
//     is a finding.
//   FuzzSeeds(): valid inputs built in code from the writers and fixtures, each of which the reader must accept
//     (so the target reaches past the first check); `--write-seeds DIR` writes them out as the starting corpus.
//
// The same target builds two ways (tests/fuzz/CMakeLists.txt): with clang and -DSATSPLAT_FUZZ=ON against
// libFuzzer (coverage-guided, tests/fuzz/run_fuzzers.sh), and in the normal build against fuzz_driver.cc, which
// replays the seeds and a fixed number of seeded random mutations of them (the short pass that ctest runs).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "util/error.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size);

namespace satsplat::fuzz {

// The target's valid seed inputs (non-empty).
std::vector<std::string> FuzzSeeds();

// Feeds the bytes to the target's reader: true when it accepted them, false when it refused them with
// satsplat::Error; anything else propagates (a finding). LLVMFuzzerTestOneInput (fuzz_common.cc) calls it.
bool FuzzRead(const std::string& bytes);

// Runs `read` on the bytes and returns whether the reader accepted them; satsplat::Error means refused
// (a clean refusal), anything else propagates (a finding).
template <typename Read>
bool Accepts(Read&& read) {
  try {
    read();
    return true;
  } catch (const Error&) {
    return false;
  }
}

// A file holding `bytes` for readers that take a path: one per process under the temporary folder, rewritten
// each call (the name has the extension the reader expects).
std::filesystem::path InputFile(const std::string& bytes, const std::string& extension);

// The whole content of a file (seeds made by the writers).
std::string ReadBytes(const std::filesystem::path& path);

}  // namespace satsplat::fuzz
