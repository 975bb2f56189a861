#pragma once
// NumPy .npy arrays of embeddings (docs/eval.md, "Feature files"; the worker protocol's embed outputs,
// docs/formats.md): 2-D or one vector, C order, float32 or float64, in either
// byte order. Format: https://numpy.org/doc/stable/reference/generated/numpy.lib.format.html (versions 1.0, 2.0
// and 3.0: the magic "\x93NUMPY", a version, a little-endian header length, a Python-literal header dict).

#include <cstdint>
#include <filesystem>
#include <vector>

namespace satsplat::io {

// A 2-D array of rows x cols values, row-major, widened to double.
struct NpyMatrix {
  std::int64_t rows = 0, cols = 0;
  std::vector<double> data;
  double at(std::int64_t row, std::int64_t col) const { return data[static_cast<std::size_t>(row * cols + col)]; }
};

// Reads a 2-D float32 / float64 C-order .npy file. Throws FileError naming the path for anything else: not a
// .npy file, an unknown version, a header it cannot parse, another dtype, Fortran order, not 2-D, truncated data.
NpyMatrix ReadNpyMatrix(const std::filesystem::path& path);

// Writes `matrix` as a version 1.0 .npy file ('<f8', or '<f4' when float32), atomically. For tests and for the
// features a model worker will write.
void WriteNpyMatrix(const std::filesystem::path& path, const NpyMatrix& matrix, bool float32 = false);

// One feature vector (a worker's `embed` output): shape (D,) or (1, D), float32 or float64, D > 0; FileError as
// ReadNpyMatrix's otherwise. The writer writes float32 of shape (D,), atomically.
std::vector<float> ReadNpyVector(const std::filesystem::path& path);
void WriteNpyVector(const std::filesystem::path& path, const std::vector<float>& values);

}  // namespace satsplat::io
