#pragma once
// One process per output folder: an advisory lock (flock) on a file in the folder, released when the holder
// exits or dies (the kernel drops it with the descriptor), so a crashed run never leaves a stale lock. The file
// names the holder (host, pid, time) so that the refusal can say who holds it.

#include <filesystem>
#include <string>

namespace satsplat {

class FolderLock {
 public:
  // Takes the lock on `folder`/kFolderLockFile, creating the folder if needed. FileError naming the folder and
  // the holder (host, pid, since) when another process (or another FolderLock in this one) holds it.
  explicit FolderLock(const std::filesystem::path& folder);
  ~FolderLock();
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

 private:
  int fd_ = -1;
};

// The lock file's name inside the folder.
inline constexpr const char* kFolderLockFile = ".satsplat.lock";

}  // namespace satsplat
