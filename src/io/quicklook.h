#pragma once
// Quicklook pictures: 8-bit RGB PNGs written through GDAL's PNG driver (atomically), a perceptual sequential
// colour map, a diverging one for signed errors, and a hill-shade for height maps.

#include <array>
#include <cstdint>
#include <filesystem>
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

// Writes an 8-bit RGB PNG; atomic (temporary name beside it, then rename). Throws FileError naming the path.
void WritePng(const std::filesystem::path& path, const RgbImage& image);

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

}  // namespace satsplat::io
