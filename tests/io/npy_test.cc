#include "io/npy.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include "util/error.h"

namespace satsplat::io {
namespace {
namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_npy_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

// A .npy file by hand: magic, version, header length (2 bytes for 1.x, 4 for 2.x), the dict, the payload.
void WriteRaw(const fs::path& path, int major, const std::string& dict, const std::string& payload) {
  std::string header = dict;
  const std::size_t prefix = 6 + 2 + (major == 1 ? 2 : 4);
  while ((prefix + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::string bytes = "\x93NUMPY";
  bytes += static_cast<char>(major);
  bytes += '\0';
  const std::size_t n = header.size();
  bytes += static_cast<char>(n & 0xff);
  bytes += static_cast<char>((n >> 8) & 0xff);
  if (major != 1) {
    bytes += '\0';
    bytes += '\0';
  }
  std::ofstream(path, std::ios::binary) << bytes << header << payload;
}

template <typename T>
std::string Payload(std::initializer_list<T> values, bool swap = false) {
  std::string s;
  for (T v : values) {
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (swap) std::reverse(b, b + sizeof(T));
    s.append(b, sizeof(T));
  }
  return s;
}

TEST(Npy, WrittenMatricesReadBack) {
  const fs::path dir = FreshDir("roundtrip");
  NpyMatrix m;
  m.rows = 3;
  m.cols = 2;
  m.data = {1.0, -2.5, 3.25, 0.0, 1e-3, 7.0};
  WriteNpyMatrix(dir / "f8.npy", m);
  WriteNpyMatrix(dir / "f4.npy", m, /*float32=*/true);
  const NpyMatrix a = ReadNpyMatrix(dir / "f8.npy");
  EXPECT_EQ(a.rows, 3);
  EXPECT_EQ(a.cols, 2);
  EXPECT_EQ(a.data, m.data);
  EXPECT_DOUBLE_EQ(a.at(1, 0), 3.25);
  const NpyMatrix b = ReadNpyMatrix(dir / "f4.npy");
  ASSERT_EQ(b.data.size(), 6u);
  for (std::size_t i = 0; i < 6; ++i) EXPECT_EQ(b.data[i], static_cast<double>(static_cast<float>(m.data[i])));
  // numpy pads the header to a multiple of 64 bytes.
  EXPECT_EQ((fs::file_size(dir / "f8.npy") - 6 * 8) % 64, 0u);
}

TEST(Npy, ReadsVersionTwoBigEndianAndNumpyStyleHeaders) {
  const fs::path dir = FreshDir("variants");
  WriteRaw(dir / "v2.npy", 2, "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 1), }",
           Payload<float>({0.5f, -1.0f}));
  const NpyMatrix v2 = ReadNpyMatrix(dir / "v2.npy");
  EXPECT_EQ(v2.rows, 2);
  EXPECT_EQ(v2.data, (std::vector<double>{0.5, -1.0}));
  WriteRaw(dir / "be.npy", 1, "{'descr': '>f8', 'fortran_order': False, 'shape': (1, 2), }",
           Payload<double>({2.0, 0.125}, /*swap=*/true));
  EXPECT_EQ(ReadNpyMatrix(dir / "be.npy").data, (std::vector<double>{2.0, 0.125}));
  // Keys in another order, double quotes.
  WriteRaw(dir / "order.npy", 1, "{\"shape\": (1, 1), \"fortran_order\": False, \"descr\": \"<f8\"}",
           Payload<double>({4.0}));
  EXPECT_EQ(ReadNpyMatrix(dir / "order.npy").data, (std::vector<double>{4.0}));
}

// The FileError names the file and contains `what`.
void ExpectFileError(const fs::path& path, const std::string& what) {
  try {
    ReadNpyMatrix(path);
    ADD_FAILURE() << "no error for " << path;
  } catch (const FileError& e) {
    EXPECT_EQ(e.path(), path.string());
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(Npy, AnythingElseIsAFileErrorNamingTheFile) {
  const fs::path dir = FreshDir("bad");
  ExpectFileError(dir / "missing.npy", "cannot open");
  std::ofstream(dir / "text.npy") << "hello, not numpy";
  ExpectFileError(dir / "text.npy", "not a NumPy");
  WriteRaw(dir / "int.npy", 1, "{'descr': '<i4', 'fortran_order': False, 'shape': (1, 1), }",
           Payload<std::int32_t>({3}));
  ExpectFileError(dir / "int.npy", "dtype '<i4'");
  WriteRaw(dir / "f2.npy", 1, "{'descr': '<f2', 'fortran_order': False, 'shape': (1, 1), }", "xx");
  ExpectFileError(dir / "f2.npy", "dtype");
  WriteRaw(dir / "fortran.npy", 1, "{'descr': '<f8', 'fortran_order': True, 'shape': (1, 1), }",
           Payload<double>({1.0}));
  ExpectFileError(dir / "fortran.npy", "Fortran");
  WriteRaw(dir / "vec.npy", 1, "{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }",
           Payload<double>({1.0, 2.0, 3.0}));
  ExpectFileError(dir / "vec.npy", "2-D");
  WriteRaw(dir / "cube.npy", 1, "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 1, 1), }",
           Payload<double>({1.0}));
  ExpectFileError(dir / "cube.npy", "2-D");
  WriteRaw(dir / "short.npy", 1, "{'descr': '<f8', 'fortran_order': False, 'shape': (2, 2), }",
           Payload<double>({1.0, 2.0, 3.0}));
  ExpectFileError(dir / "short.npy", "truncated");
  WriteRaw(dir / "huge.npy", 1, "{'descr': '<f8', 'fortran_order': False, 'shape': (4000000000, 4000000000), }",
           Payload<double>({1.0}));
  ExpectFileError(dir / "huge.npy", "truncated");
  WriteRaw(dir / "v9.npy", 9, "{}", "");
  ExpectFileError(dir / "v9.npy", "version 9");
  WriteRaw(dir / "nodict.npy", 1, "{'descr': '<f8'}", "");
  ExpectFileError(dir / "nodict.npy", "header");
}

}  // namespace
}  // namespace satsplat::io
