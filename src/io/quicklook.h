#pragma once
// Quicklook pictures: 8-bit RGB PNGs written through GDAL's PNG driver (atomically), a perceptual sequential
// colour map, a diverging one for signed errors, and a hill-shade for height maps.

#include <array>
#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace satsplat::io {

// Colour of pixels without data in every quicklook.
inline constexpr std::array<std::uint8_t, 3> kNoDataRgb{0, 0, 0};

// Hill-shade light: the cartographic convention of a light from the north-west, 45 degrees above the horizon.
inline constexpr double kDefaultHillShadeAzimuthDeg = 315.0;
inline constexpr double kDefaultHillShadeElevationDeg = 45.0;
// Shaded relief = colour * (ambient + (1 - ambient) * shade): 0.4 keeps slopes facing away from the light
// readable rather than black.
inline constexpr double kDefaultReliefAmbient = 0.4;
// Heights are stretched between these percentiles of the valid values, so a few outliers do not flatten it.
inline constexpr double kDefaultReliefLowPercentile = 2.0;
inline constexpr double kDefaultReliefHighPercentile = 98.0;

// Row-major RGB, three bytes per pixel.
struct RgbImage {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;

  RgbImage() = default;
  RgbImage(int w, int h) : width(w), height(h), rgb(static_cast<std::size_t>(w) * h * 3, 0) {}
  std::uint8_t* at(int row, int col) { return rgb.data() + (static_cast<std::size_t>(row) * width + col) * 3; }
  const std::uint8_t* at(int row, int col) const {
    return rgb.data() + (static_cast<std::size_t>(row) * width + col) * 3;
  }
};

// Writes an 8-bit RGB PNG, or RGBA with `alpha` (one byte per pixel, row-major; 0 = transparent, which
// `satsplat eval images` reads as no data); atomic (temporary name beside it, then rename). Throws FileError
// naming the path.
void WritePng(const std::filesystem::path& path, const RgbImage& image,
              const std::vector<std::uint8_t>* alpha = nullptr);

// Sequential map for t in [0, 1] (clamped): Green's (2011) cubehelix with start 0.5, -1.5 rotations, hue 1,
// restricted to [0.15, 0.95] of its range so that it never reaches the no-data black; its luminance increases
// monotonically with t.
std::array<std::uint8_t, 3> SequentialColour(double t);

// Diverging map for t in [-1, 1] (clamped): blue (negative) through white (0) to red (positive), symmetric.
std::array<std::uint8_t, 3> DivergingColour(double t);

struct HillShadeOptions {
  double azimuth_deg = kDefaultHillShadeAzimuthDeg;      // clockwise from north
  double elevation_deg = kDefaultHillShadeElevationDeg;  // above the horizon
};

// Lambertian shade in [0, 1] of a north-up height map (row 0 to the north) with pixels of pixel_x_m (east) by
// pixel_y_m (south): n . l with n the surface normal from central differences (one-sided at edges and next to
// NaN) and l the light direction. NaN heights give NaN.
std::vector<float> HillShade(const std::vector<float>& height_m, int width, int height, double pixel_x_m,
                             double pixel_y_m, const HillShadeOptions& options = {});

struct ReliefOptions {
  HillShadeOptions light;
  double ambient = kDefaultReliefAmbient;
  double low_percentile = kDefaultReliefLowPercentile;
  double high_percentile = kDefaultReliefHighPercentile;
  // When set (low < high), the colour stretch uses these heights instead of the percentiles (to give two DSMs
  // the same colours).
  double low_m = 0, high_m = 0;
};

// Colourised (SequentialColour over the height stretch), hill-shaded height map; NaN is kNoDataRgb.
RgbImage ShadedRelief(const std::vector<float>& height_m, int width, int height, double pixel_x_m,
                      double pixel_y_m, const ReliefOptions& options = {});

// Signed values through DivergingColour(value / range); NaN is kNoDataRgb.
RgbImage DivergingMap(const std::vector<float>& values, int width, int height, double range);

// The p-th percentile (0..100, nearest rank) of the finite values; NaN when there are none.
double Percentile(const std::vector<float>& values, double p);

// The heights ShadedRelief maps to the ends of its colour ramp: options.low_m/high_m when set, else the
// percentiles (low == high, or NaN, when the heights give no range).
std::pair<double, double> ReliefRange(const std::vector<float>& height_m, const ReliefOptions& options);

// ---- Quicklooks a person reads: the map beside a colour bar with its units and end values, a north mark and a
// scale bar (docs/formats.md, "Quicklooks"). Drawn with the built-in 5x7 font (io/bitmap_font.h).

// Magnification of the 5x7 font in the legends (10 x 14 pixel characters).
inline constexpr int kLegendTextScale = 2;
// Blank border around the map and between the map and the panel, pixels.
inline constexpr int kLegendMarginPx = 16;
// The colour bar: width and least height in pixels (it spans the map's height when that is larger).
inline constexpr int kLegendBarWidthPx = 20;
inline constexpr int kLegendMinBarHeightPx = 100;
// The scale bar's thickness in pixels, and the most of the map's width it may span: its length is the largest
// 1, 2 or 5 x 10^k metres within that fraction.
inline constexpr int kScaleBarThicknessPx = 6;
inline constexpr double kScaleBarMaxFraction = 0.3;
// Legend background and ink.
inline constexpr std::array<std::uint8_t, 3> kLegendPaperRgb{255, 255, 255};
inline constexpr std::array<std::uint8_t, 3> kLegendInkRgb{0, 0, 0};

// The colour ramps of the quicklooks, as a function of the position t in [0, 1] along the colour bar.
enum class ColourRamp {
  kSequential,  // SequentialColour(t): heights
  kDiverging,   // DivergingColour(2 t - 1): signed errors, white at the middle
};
std::array<std::uint8_t, 3> RampColour(ColourRamp ramp, double t);

struct MapLegend {
  ColourRamp ramp = ColourRamp::kSequential;
  double low = 0, high = 1;  // the values at the bar's bottom (t = 0) and top (t = 1), in metres
  std::string title;         // above the bar, e.g. "HEIGHT (m)"; only the font's characters
  double pixel_m = 1;        // ground size of a map pixel along the rows (east), for the scale bar; > 0
};

// Where AnnotateMap puts things, from the map's size alone (rectangles as x, y of the top-left corner, width,
// height, in the output's pixels).
struct MapLayout {
  int width = 0, height = 0;                       // the whole picture
  int map_x = 0, map_y = 0;                        // the map, copied unchanged
  int bar_x = 0, bar_y = 0, bar_w = 0, bar_h = 0;  // the colour bar, top row t = 1 .. bottom row t = 0
  int north_x = 0, north_y = 0;                    // the north arrow's tip (it points up: the maps are north-up)
  int scale_x = 0, scale_y = 0, scale_px = 0;      // the scale bar: left end, top row, length
  double scale_m = 0;                              // the ground length of the scale bar
};
MapLayout LegendLayout(int map_width, int map_height, double pixel_m);

// The largest 1, 2 or 5 x 10^k not above max_m (> 0).
double RoundScaleLength(double max_m);

// The map with its legend (MapLayout): a colour bar labelled with legend.title and its end values ("12.5 m"), a
// north arrow and a scale bar; paper white, ink black.
RgbImage AnnotateMap(const RgbImage& map, const MapLegend& legend);

// A height map as a person reads it: ShadedRelief (the hill-shade under the height colours) with the legend
// "HEIGHT (m)" over its stretch.
RgbImage HeightQuicklook(const std::vector<float>& height_m, int width, int height, double pixel_x_m,
                         double pixel_y_m, const ReliefOptions& options = {});

// A signed error map as a person reads it: DivergingMap over +-range_m with the legend "ERROR (m)".
RgbImage ErrorQuicklook(const std::vector<float>& error_m, int width, int height, double pixel_m, double range_m);

}  // namespace satsplat::io
