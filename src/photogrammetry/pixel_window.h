#pragma once
// A window of an image's pixels, the unit in which the photogrammetry steps read images (GDAL windows: a
// delivery can be 40,000 pixels a side).

namespace satsplat::photogrammetry {

// Columns [col0, col0 + width), rows [row0, row0 + height), pixels of the full image.
struct PixelWindow {
  int col0 = 0, row0 = 0, width = 0, height = 0;
  bool empty() const { return width <= 0 || height <= 0; }
};

}  // namespace satsplat::photogrammetry
