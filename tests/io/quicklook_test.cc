#include "io/quicklook.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <numbers>

#include "io/bitmap_font.h"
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

// The PNG's pixel (row, col) as bytes.
std::array<std::uint8_t, 3> PixelOf(const Image& img, int row, int col) {
  return {std::uint8_t(img.at(0, row, col)), std::uint8_t(img.at(1, row, col)), std::uint8_t(img.at(2, row, col))};
}

// Whether the PNG's rectangle at (x, y) equals text drawn there by DrawText on paper (the label is what it says).
bool ShowsText(const Image& img, int x, int y, const std::string& text) {
  const int w = TextWidth(text, kLegendTextScale), h = kGlyphHeight * kLegendTextScale;
  RgbImage expected(w, h);
  std::fill(expected.rgb.begin(), expected.rgb.end(), kLegendPaperRgb[0]);
  DrawText(expected, 0, 0, text, kLegendTextScale, kLegendInkRgb);
  int ink = 0;
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      if (PixelOf(img, y + r, x + c) !=
          std::array{expected.at(r, c)[0], expected.at(r, c)[1], expected.at(r, c)[2]})
        return false;
      ink += expected.at(r, c)[0] == kLegendInkRgb[0];
    }
  return ink > 0;
}

TEST(Quicklook, FontDrawsGlyphsAndRefusesUnknownCharacters) {
  RgbImage img(TextWidth("1-", 1), kGlyphHeight);
  EXPECT_EQ(img.width, 2 * kGlyphWidth + kGlyphSpacing);
  DrawText(img, 0, 0, "1-", 1, {255, 0, 0});
  // '1': the top of its stem is column 2 of row 0; '-' is a full row 3 in the second cell.
  EXPECT_EQ(img.at(0, 2)[0], 255);
  EXPECT_EQ(img.at(0, 0)[0], 0);
  for (int c = 0; c < kGlyphWidth; ++c) EXPECT_EQ(img.at(3, kGlyphWidth + kGlyphSpacing + c)[0], 255) << c;
  EXPECT_EQ(img.at(2, kGlyphWidth + kGlyphSpacing)[0], 0);
  for (const char c : std::string("0123456789.-+() mHEIGHTERORN")) EXPECT_TRUE(HasGlyph(c)) << c;
  EXPECT_FALSE(HasGlyph('?'));
  EXPECT_THROW(DrawText(img, 0, 0, "?", 1, {255, 0, 0}), std::exception);
}

TEST(Quicklook, ScaleBarLengthIsARoundNumberOfMetres) {
  EXPECT_DOUBLE_EQ(RoundScaleLength(9.6), 5.0);
  EXPECT_DOUBLE_EQ(RoundScaleLength(10.0), 10.0);
  EXPECT_DOUBLE_EQ(RoundScaleLength(0.35), 0.2);
  EXPECT_DOUBLE_EQ(RoundScaleLength(199.0), 100.0);
  EXPECT_DOUBLE_EQ(RoundScaleLength(250.0), 200.0);
  EXPECT_THROW(RoundScaleLength(0.0), std::exception);
}

TEST(Quicklook, HeightQuicklookHasTheMapAColourBarInRampOrderLabelsNorthAndScale) {
  const fs::path d = FreshDir("legend");
  const int w = 64, h = 48;
  const double gsd = 0.5;
  std::vector<float> z(std::size_t(w) * h);
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) z[std::size_t(r) * w + c] = float(10 + 0.25 * c);  // 10 .. 25.75 m
  ReliefOptions o;
  o.low_m = 10;
  o.high_m = 25.5;
  WritePng(d / "dsm.png", HeightQuicklook(z, w, h, gsd, gsd, o));
  const MapLayout l = LegendLayout(w, h, gsd);
  const Image img = RasterFile(d / "dsm.png").Read();
  ASSERT_EQ(img.width, l.width);
  ASSERT_EQ(img.height, l.height);
  EXPECT_GT(l.width, w + l.bar_w);
  EXPECT_GT(l.height, h);
  // The map itself, unchanged (the shaded relief).
  const RgbImage relief = ShadedRelief(z, w, h, gsd, gsd, o);
  for (int r = 0; r < h; r += 7)
    for (int c = 0; c < w; c += 5)
      EXPECT_EQ(PixelOf(img, l.map_y + r, l.map_x + c),
                (std::array{relief.at(r, c)[0], relief.at(r, c)[1], relief.at(r, c)[2]}))
          << r << " " << c;
  // The bar: every row the sequential ramp at its position, bottom (low) to top (high), luminance rising.
  ASSERT_GE(l.bar_h, kLegendMinBarHeightPx);
  double last = -1;
  for (int r = l.bar_h - 1; r >= 0; --r) {
    const double t = 1.0 - (r + 0.5) / l.bar_h;
    const auto px = PixelOf(img, l.bar_y + r, l.bar_x + l.bar_w / 2);
    EXPECT_EQ(px, SequentialColour(t)) << r;
    EXPECT_EQ(PixelOf(img, l.bar_y + r, l.bar_x), px) << "bar rows are uniform";
    const double lum = Luminance(px);
    EXPECT_GE(lum, last) << r;
    last = lum;
  }
  EXPECT_GT(Luminance(PixelOf(img, l.bar_y, l.bar_x)),
            Luminance(PixelOf(img, l.bar_y + l.bar_h - 1, l.bar_x)) + 100);
  // The labels: units in the title, the stretch's ends beside the bar's ends.
  const int label_x = l.bar_x + l.bar_w + 6;
  const int char_h = kGlyphHeight * kLegendTextScale;
  EXPECT_TRUE(ShowsText(img, label_x, l.bar_y, "25.5 m"));
  EXPECT_TRUE(ShowsText(img, label_x, l.bar_y + l.bar_h - char_h, "10.0 m"));
  EXPECT_TRUE(ShowsText(img, l.bar_x, l.bar_y - 8 - char_h, "HEIGHT (m)"));
  // North: the arrow's tip is ink, the paper either side of it is not.
  EXPECT_EQ(PixelOf(img, l.north_y, l.north_x), kLegendInkRgb);
  EXPECT_EQ(PixelOf(img, l.north_y, l.north_x + 5), kLegendPaperRgb);
  EXPECT_EQ(PixelOf(img, l.north_y + 19, l.north_x + 5), kLegendInkRgb) << "the arrow widens downwards";
  // The scale bar: 64 px x 0.5 m = 32 m wide, at most 30 % of it = 9.6 m, so 5 m = 10 pixels of ink.
  EXPECT_DOUBLE_EQ(l.scale_m, 5.0);
  int run = 0;
  for (int c = 0; c < l.width && PixelOf(img, l.scale_y + 1, c) != kLegendInkRgb; ++c) {
    EXPECT_EQ(PixelOf(img, l.scale_y + 1, c), kLegendPaperRgb);
  }
  for (int c = l.map_x; PixelOf(img, l.scale_y + 1, c) == kLegendInkRgb; ++c) ++run;
  EXPECT_EQ(run, int(std::lround(5.0 / gsd)));
  EXPECT_TRUE(ShowsText(img, l.scale_x + run + 6, l.scale_y + (kScaleBarThicknessPx - char_h) / 2, "5 m"));
}

TEST(Quicklook, ErrorQuicklookBarRunsBlueWhiteRedWithSignedLabels) {
  const int w = 300, h = 200;
  const double gsd = 0.3;
  const std::vector<float> err(std::size_t(w) * h, 0.f);
  const Image img = [&] {
    const fs::path d = FreshDir("error_legend");
    WritePng(d / "error.png", ErrorQuicklook(err, w, h, gsd, 5.0));
    return RasterFile(d / "error.png").Read();
  }();
  const MapLayout l = LegendLayout(w, h, gsd);
  ASSERT_EQ(img.width, l.width);
  ASSERT_EQ(img.height, l.height);
  EXPECT_EQ(l.bar_y + l.bar_h, l.map_y + h) << "a tall map's bar ends with it";
  for (int r = 0; r < l.bar_h; ++r) {
    const double t = 1.0 - (r + 0.5) / l.bar_h;
    EXPECT_EQ(PixelOf(img, l.bar_y + r, l.bar_x + 3), DivergingColour(2 * t - 1)) << r;
  }
  const auto top = PixelOf(img, l.bar_y, l.bar_x), bottom = PixelOf(img, l.bar_y + l.bar_h - 1, l.bar_x);
  EXPECT_GT(top[0], top[2]);        // red at +5 m
  EXPECT_GT(bottom[2], bottom[0]);  // blue at -5 m
  const int label_x = l.bar_x + l.bar_w + 6, char_h = kGlyphHeight * kLegendTextScale;
  EXPECT_TRUE(ShowsText(img, label_x, l.bar_y, "5.0 m"));
  EXPECT_TRUE(ShowsText(img, label_x, l.bar_y + l.bar_h - char_h, "-5.0 m"));
  EXPECT_TRUE(ShowsText(img, label_x, l.bar_y + (l.bar_h - char_h) / 2, "0.0 m"));
  EXPECT_TRUE(ShowsText(img, l.bar_x, l.bar_y - 8 - char_h, "ERROR (m)"));
  // 90 m wide: 27 m at most, a 20 m bar of 67 pixels.
  EXPECT_DOUBLE_EQ(l.scale_m, 20.0);
  EXPECT_EQ(l.scale_px, int(std::lround(20.0 / gsd)));
  EXPECT_EQ(PixelOf(img, l.scale_y + 1, l.scale_x + l.scale_px - 1), kLegendInkRgb);
  EXPECT_EQ(PixelOf(img, l.scale_y + 1, l.scale_x + l.scale_px), kLegendPaperRgb);
}

}  // namespace
}  // namespace satsplat::io
