#include "worker/files.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "test_util.h"
#include "util/atomic_file.h"

namespace satsplat::worker {
namespace {

namespace fs = std::filesystem;

io::Image Constant(int w, int h, int bands, float v) { return io::Image(w, h, bands, v); }

TEST(WorkerFiles, NpyRoundTripIsNumpyFormat1) {
  const fs::path dir = testing::FreshDir("worker", "npy");
  const std::vector<float> values{0.f, 1.5f, -2.25f, 1e-7f};
  WriteNpy(dir / "e.npy", values);
  EXPECT_EQ(ReadNpy(dir / "e.npy"), values);
  const std::string bytes = ReadTextFile(dir / "e.npy");
  EXPECT_EQ(bytes.substr(0, 6), "\x93NUMPY");
  EXPECT_EQ((bytes.size() - values.size() * 4) % 64, 0u);  // the data starts 64-byte aligned
  EXPECT_NE(bytes.find("'shape': (4,)"), std::string::npos);
}

TEST(WorkerFiles, NpyErrorsNameTheProblem) {
  const fs::path dir = testing::FreshDir("worker", "npy_bad");
  WriteTextAtomically(dir / "text.npy", "hello");
  EXPECT_NE(testing::AnyErrorOf([&] { ReadNpy(dir / "text.npy"); }).find("not a NumPy .npy file"),
            std::string::npos);
  std::string bytes = std::string("\x93NUMPY\x01\x00", 8);
  std::string header = "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }";
  header.append(64 - (10 + header.size() + 1) % 64, ' ');
  header += '\n';
  bytes += static_cast<char>(header.size());
  bytes += '\0';
  bytes += header + std::string(16, '\0');
  WriteTextAtomically(dir / "f8.npy", bytes);
  EXPECT_EQ(ReadNpy(dir / "f8.npy"), (std::vector<float>{0.f, 0.f}));  // float64 is widened as float32 is
  WriteNpy(dir / "nan.npy", {1.f, std::numeric_limits<float>::quiet_NaN()});
  EXPECT_NE(testing::AnyErrorOf([&] { ReadNpy(dir / "nan.npy"); }).find("non-finite value at index 1"),
            std::string::npos);
  WriteNpy(dir / "empty.npy", {});
  EXPECT_NE(
      testing::AnyErrorOf([&] { ReadNpy(dir / "empty.npy"); }).find("expected a feature vector of shape (D,)"),
      std::string::npos);
}

TEST(WorkerFiles, ValidateImageChecksBandsSizeFinitenessAndRange) {
  const fs::path dir = testing::FreshDir("worker", "validate");
  WriteImage(dir / "ok.tif", Constant(8, 6, 3, 0.5f));
  EXPECT_NO_THROW(ValidateImage(dir / "ok.tif", 3, 8, 6, true));
  EXPECT_NE(testing::AnyErrorOf([&] {
              ValidateImage(dir / "ok.tif", 3, 16, 12, true);
            }).find("is 8x6, expected the requested 16x12"),
            std::string::npos);
  EXPECT_NE(
      testing::AnyErrorOf([&] { ValidateImage(dir / "ok.tif", 1, 8, 6, true); }).find("has 3 bands, expected 1"),
      std::string::npos);
  io::Image bad = Constant(8, 6, 3, 0.5f);
  bad.at(1, 2, 3) = std::numeric_limits<float>::infinity();
  WriteImage(dir / "inf.tif", bad);
  EXPECT_NE(testing::AnyErrorOf([&] {
              ValidateImage(dir / "inf.tif", 3, 8, 6, false);
            }).find("non-finite value at pixel (3, 2) of band 2"),
            std::string::npos);
  bad.at(1, 2, 3) = 1.25f;
  WriteImage(dir / "range.tif", bad);
  EXPECT_NO_THROW(ValidateImage(dir / "range.tif", 3, 8, 6, false));
  EXPECT_NE(testing::AnyErrorOf([&] { ValidateImage(dir / "range.tif", 3, 8, 6, true); }).find("outside [0, 1]"),
            std::string::npos);
  EXPECT_NE(testing::AnyErrorOf([&] {
              ValidateImage(dir / "none.tif", 3, 8, 6, true);
            }).find("the worker wrote no file"),
            std::string::npos);
}

TEST(WorkerFiles, HolesAreNonFiniteOrLowAlpha) {
  io::Image rgba = Constant(4, 1, 4, 1.0f);
  rgba.at(3, 0, 1) = 0.0f;                                     // alpha 0
  rgba.at(0, 0, 2) = std::numeric_limits<float>::quiet_NaN();  // colour NaN
  rgba.at(3, 0, 3) = kHoleAlpha;                               // at the threshold: covered
  EXPECT_EQ(HoleMask(rgba), (std::vector<unsigned char>{0, 1, 1, 0}));
  const fs::path dir = testing::FreshDir("worker", "input");
  WriteImage(dir / "two.tif", Constant(4, 4, 2, 0.f));
  EXPECT_NE(
      testing::AnyErrorOf([&] { ReadInputImage(dir / "two.tif"); }).find("has 2 bands, expected 3 (RGB) or 4"),
      std::string::npos);
}

}  // namespace
}  // namespace satsplat::worker
