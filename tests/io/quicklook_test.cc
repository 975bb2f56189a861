#include "io/quicklook.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>

#include "io/raster.h"
#include "util/error.h"

namespace satsplat::io {
namespace {
namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("satsplat_quicklook_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

double Luminance(const std::array<std::uint8_t, 3>& c) { return 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2]; }

TEST(Quicklook, PngRoundTripsThroughGdalAndLeavesNoTemporary) {
  const fs::path d = FreshDir("png");
  RgbImage img(5, 3);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 5; ++c) {
      img.at(r, c)[0] = static_cast<std::uint8_t>(10 * c);
      img.at(r, c)[1] = static_cast<std::uint8_t>(50 * r);
      img.at(r, c)[2] = static_cast<std::uint8_t>(200 + c + r);
    }
  WritePng(d / "q.png", img);
  EXPECT_EQ(std::distance(fs::directory_iterator(d), fs::directory_iterator()), 1) << "temporary or side-car left";
  RasterFile f(d / "q.png");
  EXPECT_EQ(f.width(), 5);
  EXPECT_EQ(f.height(), 3);
  ASSERT_EQ(f.bands(), 3);
  EXPECT_EQ(f.sample_type(), SampleType::kByte);
  const Image back = f.Read();
  for (int b = 0; b < 3; ++b)
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 5; ++c) EXPECT_EQ(back.at(b, r, c), float(img.at(r, c)[b])) << b << r << c;
}

TEST(Quicklook, UnwritablePathIsAFileError) {
  const fs::path d = FreshDir("bad");
  RgbImage img(2, 2);
  try {
    WritePng(d / "missing_folder" / "q.png", img);
    FAIL() << "expected a FileError";
  } catch (const FileError& e) {
    EXPECT_NE(std::string(e.what()).find("q.png"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(d / "missing_folder"));
}

TEST(Quicklook, SequentialMapLuminanceIncreasesAndAvoidsNoDataBlack) {
  double previous = -1;
  for (int i = 0; i <= 100; ++i) {
    const double l = Luminance(SequentialColour(i / 100.0));
    EXPECT_GT(l, previous - 1.0) << i;  // monotone up to byte rounding
    previous = l;
  }
  EXPECT_GT(Luminance(SequentialColour(1.0)) - Luminance(SequentialColour(0.0)), 150);
  EXPECT_GT(Luminance(SequentialColour(0.0)), 20);
  EXPECT_EQ(SequentialColour(-3.0), SequentialColour(0.0));
  EXPECT_EQ(SequentialColour(7.0), SequentialColour(1.0));
}

TEST(Quicklook, DivergingMapIsWhiteAtZeroBlueBelowRedAbove) {
  EXPECT_EQ(DivergingColour(0.0), (std::array<std::uint8_t, 3>{255, 255, 255}));
  const auto lo = DivergingColour(-1.0), hi = DivergingColour(1.0);
  EXPECT_GT(lo[2], lo[0]);
  EXPECT_GT(hi[0], hi[2]);
  EXPECT_EQ(DivergingColour(-5.0), lo);
  EXPECT_NEAR(Luminance(DivergingColour(-0.5)), Luminance(DivergingColour(0.5)), 40);
}

TEST(Quicklook, HillShadeOfPlanes) {
  const int w = 9, h = 7;
  const double px = 0.5;
  const HillShadeOptions light;                   // from the north-west, 45 degrees up
  const auto plane = [&](double gx, double gy) {  // z = gx * east + gy * north
    std::vector<float> z(static_cast<std::size_t>(w) * h);
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) z[static_cast<std::size_t>(r) * w + c] = float(gx * c * px - gy * r * px);
    return z;
  };
  const auto flat = HillShade(plane(0, 0), w, h, px, px, light);
  for (const float s : flat) EXPECT_NEAR(s, std::sin(std::numbers::pi / 4), 1e-6);
  // Slope rising to the south-east faces the north-west light: brighter than flat; the opposite slope darker.
  const auto facing = HillShade(plane(0.7, -0.7), w, h, px, px, light);
  const auto away = HillShade(plane(-0.7, 0.7), w, h, px, px, light);
  for (std::size_t i = 0; i < flat.size(); ++i) {
    EXPECT_GT(facing[i], flat[i] + 0.1);
    EXPECT_LT(away[i], flat[i] - 0.1);
  }
  // Normal along the light direction: full light.
  const double g = 1.0 / std::sqrt(2.0);  // |grad| = 1 gives a 45 degree slope, normal elevation 45 degrees
  const auto lit = HillShade(plane(g, -g), w, h, px, px, light);
  EXPECT_NEAR(lit[3 * w + 4], 1.0, 1e-5);
  // NaN stays NaN and its neighbours still get a value.
  auto z = plane(0, 0);
  z[3 * w + 4] = std::numeric_limits<float>::quiet_NaN();
  const auto holed = HillShade(z, w, h, px, px, light);
  EXPECT_TRUE(std::isnan(holed[3 * w + 4]));
  EXPECT_NEAR(holed[3 * w + 5], std::sin(std::numbers::pi / 4), 1e-6);
}

TEST(Quicklook, ShadedReliefColoursByHeightAndBlacksOutNoData) {
  const int w = 20, h = 4;
  std::vector<float> z(static_cast<std::size_t>(w) * h);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) z[static_cast<std::size_t>(r) * w + c] = float(c);  // a ramp to the east
  z[0] = std::numeric_limits<float>::quiet_NaN();
  ReliefOptions o;
  o.low_m = 0;
  o.high_m = 19;
  const RgbImage img = ShadedRelief(z, w, h, 0.5, 0.5, o);
  EXPECT_EQ(img.at(0, 0)[0], kNoDataRgb[0]);
  EXPECT_EQ(img.at(0, 0)[1], kNoDataRgb[1]);
  const auto lum = [&](int c) {
    return 0.2126 * img.at(2, c)[0] + 0.7152 * img.at(2, c)[1] + 0.0722 * img.at(2, c)[2];
  };
  EXPECT_GT(lum(18), lum(2) + 50);  // same shade (constant slope), higher is lighter
}

TEST(Quicklook, PercentileIgnoresNaN) {
  std::vector<float> v{std::numeric_limits<float>::quiet_NaN(), 4, 1, 3, 2, 0};
  EXPECT_EQ(Percentile(v, 0), 0);
  EXPECT_EQ(Percentile(v, 100), 4);
  EXPECT_EQ(Percentile(v, 50), 2);
  EXPECT_TRUE(std::isnan(Percentile({std::numeric_limits<float>::quiet_NaN()}, 50)));
}

TEST(Quicklook, DivergingMapMarksNoData) {
  const RgbImage img = DivergingMap({-10.f, 0.f, std::numeric_limits<float>::quiet_NaN()}, 3, 1, 5.0);
  EXPECT_EQ(img.at(0, 1)[0], 255);
  EXPECT_EQ(img.at(0, 2)[0], kNoDataRgb[0]);
  EXPECT_EQ(img.at(0, 0)[2], DivergingColour(-1)[2]);
}

}  // namespace
}  // namespace satsplat::io
