#include "util/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "util/error.h"

namespace satsplat {
namespace fs = std::filesystem;

fs::path TemporaryPathFor(const fs::path& target) {
  static std::atomic<unsigned> counter{0};
  const auto name = fmt::format(".tmp-{}-{}-{}", ::getpid(), counter.fetch_add(1), target.filename().string());
  return target.parent_path() / name;
}

void WriteAtomically(const fs::path& target, const std::function<void(const fs::path& tmp)>& write) {
  const fs::path tmp = TemporaryPathFor(target);
  try {
    write(tmp);
    std::error_code ec;
    fs::rename(tmp, target, ec);
    if (ec) FailFile(target.string(), "cannot rename temporary file into place: {}", ec.message());
  } catch (...) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    throw;
  }
}

void WriteTextAtomically(const fs::path& target, const std::string& text) {
  WriteAtomically(target, [&](const fs::path& tmp) {
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd < 0) FailFile(target.string(), "cannot create file: {}", std::strerror(errno));
    const char* data = text.data();
    std::size_t left = text.size();
    while (left > 0) {
      const ssize_t n = ::write(fd, data, left);
      if (n < 0) {
        if (errno == EINTR) continue;
        const int err = errno;
        ::close(fd);
        FailFile(target.string(), "write failed: {}", std::strerror(err));
      }
      data += n;
      left -= static_cast<std::size_t>(n);
    }
    if (::fsync(fd) != 0 || ::close(fd) != 0) FailFile(target.string(), "cannot flush file: {}", std::strerror(errno));
  });
}

std::string ReadTextFile(const fs::path& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) FailFile(path.string(), "no such file");
  if (fs::is_directory(path, ec)) FailFile(path.string(), "is a directory, expected a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) FailFile(path.string(), "cannot open for reading");
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) FailFile(path.string(), "read error");
  return ss.str();
}

}  // namespace satsplat
