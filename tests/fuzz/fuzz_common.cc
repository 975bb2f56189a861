#include <unistd.h>

#include <fstream>
#include <iterator>

#include "fuzz_target.h"
#include "util/error.h"

namespace satsplat::fuzz {
namespace fs = std::filesystem;

fs::path InputFile(const std::string& bytes, const std::string& extension) {
  const fs::path path = fs::temp_directory_path() / ("satsplat-fuzz-" + std::to_string(::getpid()) + extension);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) FailFile(path.string(), "cannot write the fuzz input");
  return path;
}

std::string ReadBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) FailFile(path.string(), "cannot read the seed");
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

}  // namespace satsplat::fuzz

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  satsplat::fuzz::FuzzRead(std::string(reinterpret_cast<const char*>(data), size));
  return 0;
}
