#include "worker/files.h"

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <string>

#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::worker {
namespace fs = std::filesystem;
namespace {

// NumPy's format 1.0: magic, version, a little-endian uint16 header length, then a Python dict literal padded
// with spaces and a newline so that the data starts at a multiple of kNpyAlignment bytes.
constexpr char kNpyMagic[] = "\x93NUMPY";
constexpr std::size_t kNpyMagicBytes = 6;
constexpr std::size_t kNpyPreambleBytes = kNpyMagicBytes + 2 + 2;
constexpr std::size_t kNpyAlignment = 64;

}  // namespace

io::Image ReadInputImage(const fs::path& path) {
  io::RasterFile file(path);
  if (file.bands() != kRgbBands && file.bands() != kRgbAlphaBands)
    FailFile(path.string(), "has {} bands, expected {} (RGB) or {} (RGB and alpha)", file.bands(), kRgbBands,
             kRgbAlphaBands);
  return file.Read();
}

void WriteImage(const fs::path& path, const io::Image& image) {
  io::GeoTiffOptions options;
  options.type = io::SampleType::kFloat32;
  options.compress = false;
  io::WriteGeoTiff(path, image, options);
}

std::vector<unsigned char> HoleMask(const io::Image& input) {
  const std::size_t n = static_cast<std::size_t>(input.width) * input.height;
  std::vector<unsigned char> hole(n, 0);
  for (int b = 0; b < input.bands; ++b) {
    const float* p = input.plane(b);
    const bool is_alpha = b == kRgbBands;
    for (std::size_t i = 0; i < n; ++i)
      if (!std::isfinite(p[i]) || (is_alpha && p[i] < kHoleAlpha)) hole[i] = 1;
  }
  return hole;
}

void ValidateImage(const fs::path& path, int bands, int width, int height, bool unit_range) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) FailFile(path.string(), "the worker wrote no file");
  io::RasterFile file(path);
  if (file.bands() != bands) FailFile(path.string(), "has {} bands, expected {}", file.bands(), bands);
  if (file.width() != width || file.height() != height)
    FailFile(path.string(), "is {}x{}, expected the requested {}x{}", file.width(), file.height(), width, height);
  const io::Image image = file.Read();
  for (int b = 0; b < image.bands; ++b) {
    for (int r = 0; r < image.height; ++r) {
      for (int c = 0; c < image.width; ++c) {
        const float v = image.at(b, r, c);
        if (!std::isfinite(v))
          FailFile(path.string(), "has a non-finite value at pixel ({}, {}) of band {}", c, r, b + 1);
        if (unit_range && (v < 0.0f || v > 1.0f))
          FailFile(path.string(), "has {} at pixel ({}, {}) of band {}, outside [0, 1]", v, c, r, b + 1);
      }
    }
  }
}

void WriteNpy(const fs::path& path, const std::vector<float>& values) {
  std::string header = fmt::format("{{'descr': '<f4', 'fortran_order': False, 'shape': ({},), }}", values.size());
  const std::size_t total = kNpyPreambleBytes + header.size() + 1;
  header.append((kNpyAlignment - total % kNpyAlignment) % kNpyAlignment, ' ');
  header += '\n';
  std::string bytes(kNpyMagic, kNpyMagicBytes);
  bytes += '\x01';
  bytes += '\x00';
  bytes += static_cast<char>(header.size() & 0xff);
  bytes += static_cast<char>((header.size() >> 8) & 0xff);
  bytes += header;
  static_assert(sizeof(float) == 4, "float32");
  bytes.append(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float));  // little-endian host
  WriteTextAtomically(path, bytes);
}

std::vector<float> ReadNpy(const fs::path& path) {
  const std::string bytes = ReadTextFile(path);
  if (bytes.size() < kNpyPreambleBytes || bytes.compare(0, kNpyMagicBytes, kNpyMagic, kNpyMagicBytes) != 0)
    FailFile(path.string(), "is not a .npy file");
  const int major = static_cast<unsigned char>(bytes[kNpyMagicBytes]);
  if (major != 1) FailFile(path.string(), "is a .npy file of format {}, expected 1.0", major);
  const std::size_t header_len =
      static_cast<unsigned char>(bytes[8]) | (static_cast<unsigned char>(bytes[9]) << 8);
  if (bytes.size() < kNpyPreambleBytes + header_len) FailFile(path.string(), "has a truncated .npy header");
  const std::string header = bytes.substr(kNpyPreambleBytes, header_len);
  if (header.find("'descr': '<f4'") == std::string::npos)
    FailFile(path.string(), "is not float32 ('<f4'): {}", header.substr(0, header.find('\n')));
  if (header.find("'fortran_order': False") == std::string::npos)
    FailFile(path.string(), "is in Fortran order, expected C order");
  const std::size_t open = header.find("'shape': (");
  const std::size_t close = open == std::string::npos ? open : header.find(')', open);
  if (close == std::string::npos) FailFile(path.string(), "has no shape in its .npy header");
  const std::string shape = header.substr(open + 10, close - open - 10);
  std::vector<std::size_t> dims;
  for (std::size_t pos = 0; pos < shape.size();) {
    const std::size_t comma = shape.find(',', pos);
    const std::string item = shape.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    const std::size_t first = item.find_first_not_of(' ');
    if (first != std::string::npos) {
      std::size_t dim = 0;
      const auto [end, err] = std::from_chars(item.data() + first, item.data() + item.size(), dim);
      if (err != std::errc() || end != item.data() + item.size())
        FailFile(path.string(), "has a malformed .npy shape ({})", shape);
      dims.push_back(dim);
    }
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  const bool vector_shape = dims.size() == 1 || (dims.size() == 2 && dims[0] == 1);
  if (!vector_shape || dims.back() == 0) FailFile(path.string(), "has shape ({}), expected (D,)", shape);
  const std::size_t count = dims.back();
  const std::size_t data_start = kNpyPreambleBytes + header_len;
  if (bytes.size() != data_start + count * sizeof(float))
    FailFile(path.string(), "holds {} bytes of data, expected {} for {} floats", bytes.size() - data_start,
             count * sizeof(float), count);
  std::vector<float> values(count);
  std::memcpy(values.data(), bytes.data() + data_start, count * sizeof(float));
  for (std::size_t i = 0; i < count; ++i)
    if (!std::isfinite(values[i])) FailFile(path.string(), "has a non-finite value at index {}", i);
  return values;
}

}  // namespace satsplat::worker
