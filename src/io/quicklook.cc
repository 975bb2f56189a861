#include "io/quicklook.h"

#include <cpl_error.h>
#include <fmt/format.h>
#include <gdal_priv.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>

#include "io/bitmap_font.h"
#include "io/raster.h"
#include "util/atomic_file.h"
#include "util/error.h"
#include "util/quantile.h"

namespace satsplat::io {
namespace fs = std::filesystem;

namespace {

// Cubehelix parameters (Green 2011, Bull. Astr. Soc. India 39, 289): start colour, rotations, hue (saturation),
// and the part of the lightness range used (dark end excluded: it would read as no data).
constexpr double kCubehelixStart = 0.5;
constexpr double kCubehelixRotations = -1.5;
constexpr double kCubehelixHue = 1.0;
constexpr double kCubehelixLow = 0.15;
constexpr double kCubehelixHigh = 0.95;

void CloseDataset(GDALDataset* ds) {
  if (ds) GDALClose(GDALDataset::ToHandle(ds));
}

std::uint8_t ToByte(double v) { return static_cast<std::uint8_t>(std::lround(std::clamp(v, 0.0, 1.0) * 255.0)); }

float HeightAt(const std::vector<float>& z, int width, int row, int col) {
  return z[static_cast<std::size_t>(row) * width + col];
}

// Derivative along one axis at (row, col): central where both neighbours exist, else one-sided, else 0.
double Derivative(const std::vector<float>& z, int width, int height, int row, int col, int drow, int dcol,
                  double step) {
  const float c = HeightAt(z, width, row, col);
  const int r0 = row - drow, c0 = col - dcol, r1 = row + drow, c1 = col + dcol;
  const bool has0 = r0 >= 0 && c0 >= 0 && std::isfinite(HeightAt(z, width, r0, c0));
  const bool has1 = r1 < height && c1 < width && std::isfinite(HeightAt(z, width, r1, c1));
  if (has0 && has1) return (double(HeightAt(z, width, r1, c1)) - HeightAt(z, width, r0, c0)) / (2 * step);
  if (has1) return (double(HeightAt(z, width, r1, c1)) - c) / step;
  if (has0) return (double(c) - HeightAt(z, width, r0, c0)) / step;
  return 0.0;
}

}  // namespace

void WritePng(const fs::path& path, const RgbImage& image, const std::vector<std::uint8_t>* alpha) {
  InitGdal();
  SATSPLAT_CHECK(image.width > 0 && image.height > 0, "empty quicklook for {}", path.string());
  SATSPLAT_CHECK(image.rgb.size() == static_cast<std::size_t>(image.width) * image.height * 3,
                 "quicklook buffer size mismatch for {}", path.string());
  SATSPLAT_CHECK(!alpha || alpha->size() == static_cast<std::size_t>(image.width) * image.height,
                 "quicklook alpha size mismatch for {}", path.string());
  const int bands = alpha ? 4 : 3;
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDriver* png = GetGDALDriverManager()->GetDriverByName("PNG");
  if (!mem || !png) FailFile(path.string(), "GDAL has no MEM or PNG driver");
  std::unique_ptr<GDALDataset, void (*)(GDALDataset*)> src(
      mem->Create("", image.width, image.height, bands, GDT_Byte, nullptr), CloseDataset);
  if (!src) FailFile(path.string(), "cannot create an in-memory image: {}", CPLGetLastErrorMsg());
  int band_map[3] = {1, 2, 3};
  if (src->RasterIO(GF_Write, 0, 0, image.width, image.height, const_cast<std::uint8_t*>(image.rgb.data()),
                    image.width, image.height, GDT_Byte, 3, band_map, 3, 3 * image.width, 1, nullptr) != CE_None) {
    FailFile(path.string(), "cannot fill the in-memory image: {}", CPLGetLastErrorMsg());
  }
  if (alpha) {
    GDALRasterBand* a = src->GetRasterBand(4);
    a->SetColorInterpretation(GCI_AlphaBand);
    if (a->RasterIO(GF_Write, 0, 0, image.width, image.height, const_cast<std::uint8_t*>(alpha->data()),
                    image.width, image.height, GDT_Byte, 0, 0, nullptr) != CE_None) {
      FailFile(path.string(), "cannot fill the in-memory alpha band: {}", CPLGetLastErrorMsg());
    }
  }
  WriteAtomically(path, [&](const fs::path& tmp) {
    CPLErrorReset();
    std::unique_ptr<GDALDataset, void (*)(GDALDataset*)> out(
        png->CreateCopy(tmp.c_str(), src.get(), FALSE, nullptr, nullptr, nullptr), CloseDataset);
    if (!out) FailFile(path.string(), "cannot write PNG: {}", CPLGetLastErrorMsg());
    out.reset();
    if (CPLGetLastErrorType() >= CE_Failure) FailFile(path.string(), "PNG write failed: {}", CPLGetLastErrorMsg());
    std::error_code ec;
    fs::remove(fs::path(tmp.string() + ".aux.xml"), ec);  // GDAL's side-car, should it ever write one
  });
}

std::array<std::uint8_t, 3> SequentialColour(double t) {
  const double l = kCubehelixLow + (kCubehelixHigh - kCubehelixLow) * std::clamp(t, 0.0, 1.0);
  const double phi = 2 * std::numbers::pi * (kCubehelixStart / 3 + kCubehelixRotations * l);
  const double a = kCubehelixHue * l * (1 - l) / 2;
  const double cp = std::cos(phi), sp = std::sin(phi);
  return {ToByte(l + a * (-0.14861 * cp + 1.78277 * sp)), ToByte(l + a * (-0.29227 * cp - 0.90649 * sp)),
          ToByte(l + a * (1.97294 * cp))};
}

std::array<std::uint8_t, 3> DivergingColour(double t) {
  t = std::clamp(t, -1.0, 1.0);
  // End colours: a saturated blue and red of similar lightness; white in the middle.
  constexpr double kBlue[3] = {0.13, 0.40, 0.80};
  constexpr double kRed[3] = {0.80, 0.15, 0.13};
  const double* end = t < 0 ? kBlue : kRed;
  const double s = std::abs(t);
  return {ToByte(1 + s * (end[0] - 1)), ToByte(1 + s * (end[1] - 1)), ToByte(1 + s * (end[2] - 1))};
}

std::vector<float> HillShade(const std::vector<float>& z, int width, int height, double pixel_x_m,
                             double pixel_y_m, const HillShadeOptions& options) {
  SATSPLAT_CHECK(z.size() == static_cast<std::size_t>(width) * height, "hill-shade: {} values for {}x{}", z.size(),
                 width, height);
  SATSPLAT_CHECK(pixel_x_m > 0 && pixel_y_m > 0, "hill-shade: pixel size must be positive");
  const double az = options.azimuth_deg * std::numbers::pi / 180,
               el = options.elevation_deg * std::numbers::pi / 180;
  // Light direction, x east, y north, z up.
  const double lx = std::sin(az) * std::cos(el), ly = std::cos(az) * std::cos(el), lz = std::sin(el);
  std::vector<float> shade(z.size(), std::numeric_limits<float>::quiet_NaN());
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      if (!std::isfinite(HeightAt(z, width, r, c))) continue;
      const double dzdx = Derivative(z, width, height, r, c, 0, 1, pixel_x_m);
      const double dzdy = -Derivative(z, width, height, r, c, 1, 0, pixel_y_m);  // rows run south
      const double norm = std::sqrt(dzdx * dzdx + dzdy * dzdy + 1);
      const double s = (-dzdx * lx - dzdy * ly + lz) / norm;
      shade[static_cast<std::size_t>(r) * width + c] = static_cast<float>(std::max(0.0, s));
    }
  }
  return shade;
}

double Percentile(const std::vector<float>& values, double p) {
  std::vector<float> v;
  v.reserve(values.size());
  for (const float x : values) {
    if (std::isfinite(x)) v.push_back(x);
  }
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  return QuantileInPlace(v, p / 100);
}

std::pair<double, double> ReliefRange(const std::vector<float>& z, const ReliefOptions& options) {
  if (options.low_m < options.high_m) return {options.low_m, options.high_m};
  return {Percentile(z, options.low_percentile), Percentile(z, options.high_percentile)};
}

RgbImage ShadedRelief(const std::vector<float>& z, int width, int height, double pixel_x_m, double pixel_y_m,
                      const ReliefOptions& options) {
  const std::vector<float> shade = HillShade(z, width, height, pixel_x_m, pixel_y_m, options.light);
  const auto [lo, hi] = ReliefRange(z, options);
  const double span = (std::isfinite(lo) && std::isfinite(hi) && hi > lo) ? hi - lo : 1.0;
  RgbImage out(width, height);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const std::size_t i = static_cast<std::size_t>(r) * width + c;
      std::uint8_t* px = out.at(r, c);
      if (!std::isfinite(z[i])) {
        std::copy(kNoDataRgb.begin(), kNoDataRgb.end(), px);
        continue;
      }
      const auto colour = SequentialColour((z[i] - lo) / span);
      const double k = options.ambient + (1 - options.ambient) * shade[i];
      for (int b = 0; b < 3; ++b) px[b] = ToByte(colour[b] / 255.0 * k);
    }
  }
  return out;
}

RgbImage DivergingMap(const std::vector<float>& values, int width, int height, double range) {
  SATSPLAT_CHECK(values.size() == static_cast<std::size_t>(width) * height, "diverging map: {} values for {}x{}",
                 values.size(), width, height);
  SATSPLAT_CHECK(range > 0, "diverging map: range must be positive");
  RgbImage out(width, height);
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const float v = values[static_cast<std::size_t>(r) * width + c];
      const auto colour = std::isfinite(v) ? DivergingColour(v / range) : kNoDataRgb;
      std::copy(colour.begin(), colour.end(), out.at(r, c));
    }
  }
  return out;
}

std::array<std::uint8_t, 3> RampColour(ColourRamp ramp, double t) {
  t = std::clamp(t, 0.0, 1.0);
  return ramp == ColourRamp::kSequential ? SequentialColour(t) : DivergingColour(2 * t - 1);
}

double RoundScaleLength(double max_m) {
  SATSPLAT_CHECK(max_m > 0 && std::isfinite(max_m), "scale bar: the longest length must be positive, not {}",
                 max_m);
  const double decade = std::pow(10.0, std::floor(std::log10(max_m)));
  for (const double step : {5.0, 2.0, 1.0}) {
    if (step * decade <= max_m * (1 + 1e-12)) return step * decade;
  }
  return decade;
}

namespace {

constexpr int kCharW = kGlyphWidth * kLegendTextScale;
constexpr int kCharH = kGlyphHeight * kLegendTextScale;
constexpr int kCharAdvance = (kGlyphWidth + kGlyphSpacing) * kLegendTextScale;
// Gaps inside the legend, pixels: between the bar and its labels, between lines of text, the north arrow's size.
constexpr int kLabelGapPx = 6;
constexpr int kLineGapPx = 8;
constexpr int kNorthArrowHalfWidthPx = 7;
constexpr int kNorthArrowHeightPx = 20;
// The labels' widest text, characters ("-1234.5 m"; the title "HEIGHT (m)").
constexpr int kLabelChars = 10;

std::string MetresLabel(double v) { return fmt::format("{:.1f} m", std::abs(v) < 0.05 ? 0.0 : v); }

void FillRect(RgbImage& img, int x, int y, int w, int h, std::array<std::uint8_t, 3> colour) {
  for (int r = std::max(0, y); r < std::min(img.height, y + h); ++r)
    for (int c = std::max(0, x); c < std::min(img.width, x + w); ++c)
      std::copy(colour.begin(), colour.end(), img.at(r, c));
}

}  // namespace

MapLayout LegendLayout(int map_width, int map_height, double pixel_m) {
  SATSPLAT_CHECK(map_width > 0 && map_height > 0, "legend: empty map");
  SATSPLAT_CHECK(pixel_m > 0 && std::isfinite(pixel_m), "legend: the pixel size must be positive, not {}",
                 pixel_m);
  MapLayout l;
  l.map_x = kLegendMarginPx;
  l.map_y = kLegendMarginPx;
  const int panel_x = l.map_x + map_width + kLegendMarginPx;
  // The panel: "N" over the arrow, the title, then the bar with its labels on its right.
  l.north_x = panel_x + kLegendBarWidthPx / 2;
  l.north_y = kLegendMarginPx + kCharH + kLabelGapPx / 2;
  const int title_y = l.north_y + kNorthArrowHeightPx + kLineGapPx;
  l.bar_x = panel_x;
  l.bar_y = title_y + kCharH + kLineGapPx;
  l.bar_w = kLegendBarWidthPx;
  l.bar_h = std::max(kLegendMinBarHeightPx, l.map_y + map_height - l.bar_y);
  const int panel_w =
      std::max(kLegendBarWidthPx + kLabelGapPx + kLabelChars * kCharAdvance, kLabelChars * kCharAdvance);
  l.width = panel_x + panel_w + kLegendMarginPx;
  // Under the map: the scale bar, its label beside it.
  const int below = std::max(l.map_y + map_height, l.bar_y + l.bar_h);
  l.scale_m = RoundScaleLength(map_width * pixel_m * kScaleBarMaxFraction);
  l.scale_px = int(std::lround(l.scale_m / pixel_m));
  l.scale_x = l.map_x;
  l.scale_y = below + kLegendMarginPx + (kCharH - kScaleBarThicknessPx) / 2;
  l.height = below + kLegendMarginPx + kCharH + kLegendMarginPx;
  return l;
}

RgbImage AnnotateMap(const RgbImage& map, const MapLegend& legend) {
  SATSPLAT_CHECK(map.rgb.size() == std::size_t(map.width) * map.height * 3, "legend: map buffer size mismatch");
  const MapLayout l = LegendLayout(map.width, map.height, legend.pixel_m);
  RgbImage out(l.width, l.height);
  FillRect(out, 0, 0, l.width, l.height, kLegendPaperRgb);
  for (int r = 0; r < map.height; ++r)
    std::copy(map.at(r, 0), map.at(r, 0) + 3 * std::size_t(map.width), out.at(l.map_y + r, l.map_x));
  // North: "N" over an arrow pointing up.
  DrawText(out, l.north_x - kCharW / 2, kLegendMarginPx, "N", kLegendTextScale, kLegendInkRgb);
  for (int dy = 0; dy < kNorthArrowHeightPx; ++dy) {
    const int half = (dy * kNorthArrowHalfWidthPx + kNorthArrowHeightPx / 2) / kNorthArrowHeightPx;
    FillRect(out, l.north_x - half, l.north_y + dy, 2 * half + 1, 1, kLegendInkRgb);
  }
  // The colour bar in a one-pixel frame, the title above it, its end values beside its ends.
  DrawText(out, l.bar_x, l.bar_y - kLineGapPx - kCharH, legend.title, kLegendTextScale, kLegendInkRgb);
  FillRect(out, l.bar_x - 1, l.bar_y - 1, l.bar_w + 2, l.bar_h + 2, kLegendInkRgb);
  for (int r = 0; r < l.bar_h; ++r) {
    const double t = 1.0 - (r + 0.5) / l.bar_h;
    FillRect(out, l.bar_x, l.bar_y + r, l.bar_w, 1, RampColour(legend.ramp, t));
  }
  const int label_x = l.bar_x + l.bar_w + kLabelGapPx;
  DrawText(out, label_x, l.bar_y, MetresLabel(legend.high), kLegendTextScale, kLegendInkRgb);
  DrawText(out, label_x, l.bar_y + l.bar_h - kCharH, MetresLabel(legend.low), kLegendTextScale, kLegendInkRgb);
  if (legend.ramp == ColourRamp::kDiverging) {
    DrawText(out, label_x, l.bar_y + (l.bar_h - kCharH) / 2, MetresLabel((legend.low + legend.high) / 2),
             kLegendTextScale, kLegendInkRgb);
  }
  // The scale bar and its length.
  FillRect(out, l.scale_x, l.scale_y, l.scale_px, kScaleBarThicknessPx, kLegendInkRgb);
  DrawText(out, l.scale_x + l.scale_px + kLabelGapPx, l.scale_y + (kScaleBarThicknessPx - kCharH) / 2,
           fmt::format("{:g} m", l.scale_m), kLegendTextScale, kLegendInkRgb);
  return out;
}

RgbImage HeightQuicklook(const std::vector<float>& z, int width, int height, double pixel_x_m, double pixel_y_m,
                         const ReliefOptions& options) {
  const auto [lo, hi] = ReliefRange(z, options);
  MapLegend legend;
  legend.ramp = ColourRamp::kSequential;
  legend.low = std::isfinite(lo) ? lo : 0.0;
  legend.high = std::isfinite(hi) ? hi : legend.low;
  legend.title = "HEIGHT (m)";
  legend.pixel_m = pixel_x_m;
  return AnnotateMap(ShadedRelief(z, width, height, pixel_x_m, pixel_y_m, options), legend);
}

RgbImage ErrorQuicklook(const std::vector<float>& error_m, int width, int height, double pixel_m, double range_m) {
  MapLegend legend;
  legend.ramp = ColourRamp::kDiverging;
  legend.low = -range_m;
  legend.high = range_m;
  legend.title = "ERROR (m)";
  legend.pixel_m = pixel_m;
  return AnnotateMap(DivergingMap(error_m, width, height, range_m), legend);
}

}  // namespace satsplat::io
