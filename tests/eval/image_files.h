#pragma once
// Image files for the tests of `satsplat eval images`: PNGs of 8 or 16 bits (with or without alpha) through
// GDAL's PNG driver, float GeoTIFFs with nodata, and smooth random textures to fill them.

#include <gdal_priv.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>
#include <string>

#include "io/raster.h"
#include "util/error.h"

namespace satsplat::eval::testing {

inline std::filesystem::path FreshImageDir(const std::string& name) {
  const std::filesystem::path d = std::filesystem::temp_directory_path() / ("satsplat_eval_images_" + name);
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

// Smooth texture on [0.1, 0.9]: uniform noise averaged over 5 x 5 pixels, stretched.
inline io::Image TextureImage(int w, int h, int bands, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  io::Image noise(w, h, bands), out(w, h, bands);
  for (float& v : noise.data) v = u(rng);
  for (int b = 0; b < bands; ++b)
    for (int r = 0; r < h; ++r)
      for (int c = 0; c < w; ++c) {
        float s = 0;
        for (int d = -2; d <= 2; ++d)
          for (int e = -2; e <= 2; ++e) s += noise.at(b, std::clamp(r + d, 0, h - 1), std::clamp(c + e, 0, w - 1));
        out.at(b, r, c) = s / 25.f;
      }
  const auto [lo, hi] = std::minmax_element(out.data.begin(), out.data.end());
  const float l = *lo, span = *hi - *lo;
  for (float& v : out.data) v = 0.1f + 0.8f * (v - l) / span;
  return out;
}

// Writes `img` (values on [0, 1]) as a PNG of 8 bits (scaled by 255) or 16 bits (by 65535), rounded.
inline void WritePngImage(const std::filesystem::path& path, const io::Image& img, bool sixteen_bit = false) {
  io::InitGdal();
  const GDALDataType type = sixteen_bit ? GDT_UInt16 : GDT_Byte;
  const double full = sixteen_bit ? 65535.0 : 255.0;
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDataset* ds = mem->Create("", img.width, img.height, img.bands, type, nullptr);
  for (int b = 0; b < img.bands; ++b) {
    std::vector<float> v(img.plane(b), img.plane(b) + static_cast<std::size_t>(img.width) * img.height);
    for (float& x : v) x = static_cast<float>(std::round(std::clamp(x, 0.f, 1.f) * full));
    if (ds->GetRasterBand(b + 1)->RasterIO(GF_Write, 0, 0, img.width, img.height, v.data(), img.width, img.height,
                                           GDT_Float32, 0, 0) != CE_None) {
      Fail("cannot fill a MEM band");
    }
  }
  GDALDriver* png = GetGDALDriverManager()->GetDriverByName("PNG");
  GDALDataset* out = png->CreateCopy(path.string().c_str(), ds, FALSE, nullptr, nullptr, nullptr);
  GDALClose(ds);
  if (out == nullptr) FailFile(path.string(), "cannot write the test PNG");
  GDALClose(out);
  std::filesystem::remove(path.string() + ".aux.xml");
}

inline void WriteFloatTiff(const std::filesystem::path& path, const io::Image& img,
                           std::optional<double> nodata = std::nullopt) {
  io::GeoTiffOptions o;
  o.nodata = nodata;
  io::WriteGeoTiff(path, img, o);
}

}  // namespace satsplat::eval::testing
