#pragma once
// The files of the worker protocol (docs/formats.md, "The worker protocol", "Files"):
// - inputs of every op: a Float32 TIFF of 3 bands (RGB in [0, 1]) or 4 bands (RGB and alpha in [0, 1]); a pixel
//   that is not finite in any band, or whose alpha is below kHoleAlpha, is a hole the render did not cover;
// - refine output: a Float32 TIFF of 3 bands in [0, 1], the requested width x height;
// - depth output: a Float32 TIFF of 1 band, finite, the requested width x height;
// - embed output: a .npy file (NumPy format 1.0), little-endian float32, shape (D,), finite.
// Every output is written atomically (a temporary name in the same folder, then rename).

#include <filesystem>
#include <vector>

#include "io/raster.h"

namespace satsplat::worker {

inline constexpr int kRgbBands = 3;
inline constexpr int kRgbAlphaBands = 4;
inline constexpr int kDepthBands = 1;
// An input pixel with alpha below this is a hole (the render's coverage; 2DGS renders are near 0 or 1).
inline constexpr float kHoleAlpha = 0.5f;

// Reads a protocol input: 3 or 4 bands, any size; throws FileError otherwise.
io::Image ReadInputImage(const std::filesystem::path& path);
// Writes a Float32 TIFF (no georeference, uncompressed: these files live for one request), atomically.
void WriteImage(const std::filesystem::path& path, const io::Image& image);

// The hole mask of an input (1 = hole), width x height row-major.
std::vector<unsigned char> HoleMask(const io::Image& input);

// Checks a worker's image output: `bands` bands of width x height, every value finite and, when unit_range, in
// [0, 1]. Throws FileError naming the path and the first problem.
void ValidateImage(const std::filesystem::path& path, int bands, int width, int height, bool unit_range);

// .npy of a float32 vector of shape (D,); written atomically (io::WriteNpyVector).
void WriteNpy(const std::filesystem::path& path, const std::vector<float>& values);
// Reads a .npy of shape (D,) or (1, D), float32 or float64, C order, every value finite (io::ReadNpyVector);
// throws FileError otherwise.
std::vector<float> ReadNpy(const std::filesystem::path& path);

}  // namespace satsplat::worker
