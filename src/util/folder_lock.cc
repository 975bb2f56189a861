#include "util/folder_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstring>
#include <ctime>
#include <fstream>
#include <sstream>

#include "util/error.h"
#include "util/time.h"

namespace satsplat {
namespace fs = std::filesystem;

FolderLock::FolderLock(const fs::path& folder) {
  fs::create_directories(folder);
  const fs::path path = folder / kFolderLockFile;
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) FailFile(path.string(), "cannot open the folder's lock file: {}", std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    std::ifstream in(path);
    std::stringstream holder;
    holder << in.rdbuf();
    std::string who = holder.str();
    while (!who.empty() && (who.back() == '\n' || who.back() == '\r')) who.pop_back();
    ::close(fd_);
    fd_ = -1;
    if (err == EWOULDBLOCK) {
      FailFile(folder.string(), "another satsplat process is writing here ({}); wait for it or use another --out",
               who.empty() ? "holder unknown" : who);
    }
    FailFile(path.string(), "cannot lock: {}", std::strerror(err));
  }
  char host[HOST_NAME_MAX + 1] = {};
  ::gethostname(host, sizeof(host) - 1);
  const std::string text = fmt::format("host {} pid {} since {}\n", host, ::getpid(),
                                       UtcTime::FromPosixSeconds(double(std::time(nullptr))).Iso8601());
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, text.data(), text.size(), 0) != ssize_t(text.size())) {
    // The lock holds without the holder's name; only the refusal message of a second process is poorer.
  }
}

FolderLock::~FolderLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the lock; the file stays (removing it would race a new holder)
}

}  // namespace satsplat
