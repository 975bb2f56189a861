#include "worker/files.h"

#include <cmath>
#include <cstdint>
#include <string>

#include "io/npy.h"
#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::worker {
namespace fs = std::filesystem;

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

void WriteNpy(const fs::path& path, const std::vector<float>& values) { io::WriteNpyVector(path, values); }

std::vector<float> ReadNpy(const fs::path& path) {
  std::vector<float> values = io::ReadNpyVector(path);
  for (std::size_t i = 0; i < values.size(); ++i)
    if (!std::isfinite(values[i])) FailFile(path.string(), "has a non-finite value at index {}", i);
  return values;
}

}  // namespace satsplat::worker
