#pragma once
// Atomic outputs: write to a temporary name beside the target, then rename, so that a reader never sees a
// half-written file under the final name (a crash leaves only a `.tmp-*` file behind).

#include <filesystem>
#include <functional>
#include <string>

namespace satsplat {

// Temporary path beside `target` (same folder, so rename is atomic on POSIX file systems).
std::filesystem::path TemporaryPathFor(const std::filesystem::path& target);

// Calls write(tmp) with a temporary path, then renames tmp to target. On any exception the temporary file is
// removed and the exception propagates; the target is untouched.
void WriteAtomically(const std::filesystem::path& target,
                     const std::function<void(const std::filesystem::path& tmp)>& write);

// Writes text to target atomically (with fsync before the rename).
void WriteTextAtomically(const std::filesystem::path& target, const std::string& text);

// Reads a whole text file; throws FileError naming the path when it cannot.
std::string ReadTextFile(const std::filesystem::path& path);

}  // namespace satsplat
