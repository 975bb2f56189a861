#pragma once
// A GeoTIFF as large as real deliveries (60,000 pixels a side) that costs only the blocks written: GDAL's
// SPARSE_OK leaves the others out of the file (they read as 0). For tests of windowed reads and of the
// allocation budget.

#include <cpl_string.h>
#include <gdal_priv.h>

#include <filesystem>
#include <stdexcept>
#include <string>

namespace satsplat::testing {

// Writes `dst`, a tiled byte GeoTIFF of width x height with `src`'s bands, georeference, RPC and metadata, and
// `src`'s pixels at its top-left corner (so `src`'s RPC still maps them); every other block is sparse.
inline void WriteSparseCopy(const std::filesystem::path& src, const std::filesystem::path& dst, int width,
                            int height) {
  GDALAllRegister();
  GDALDataset* in = static_cast<GDALDataset*>(GDALOpen(src.c_str(), GA_ReadOnly));
  if (!in) throw std::runtime_error("cannot open " + src.string());
  const int w = in->GetRasterXSize(), h = in->GetRasterYSize(), bands = in->GetRasterCount();
  char** co = nullptr;
  co = CSLSetNameValue(co, "TILED", "YES");
  co = CSLSetNameValue(co, "SPARSE_OK", "TRUE");
  co = CSLSetNameValue(co, "BIGTIFF", "YES");
  if (bands > 1) co = CSLSetNameValue(co, "INTERLEAVE", "PIXEL");
  GDALDataset* out =
      GetGDALDriverManager()->GetDriverByName("GTiff")->Create(dst.c_str(), width, height, bands, GDT_Byte, co);
  CSLDestroy(co);
  if (!out) {
    GDALClose(in);
    throw std::runtime_error("cannot create " + dst.string());
  }
  double gt[6];
  if (in->GetGeoTransform(gt) == CE_None) out->SetGeoTransform(gt);
  if (in->GetSpatialRef()) out->SetSpatialRef(in->GetSpatialRef());
  out->SetMetadata(in->GetMetadata("RPC"), "RPC");
  out->SetMetadata(in->GetMetadata());
  std::string pixels(std::size_t(w) * h, '\0');
  for (int b = 1; b <= bands; ++b) {
    out->GetRasterBand(b)->SetColorInterpretation(in->GetRasterBand(b)->GetColorInterpretation());
    if (in->GetRasterBand(b)->RasterIO(GF_Read, 0, 0, w, h, pixels.data(), w, h, GDT_Byte, 0, 0) != CE_None ||
        out->GetRasterBand(b)->RasterIO(GF_Write, 0, 0, w, h, pixels.data(), w, h, GDT_Byte, 0, 0) != CE_None) {
      GDALClose(in);
      GDALClose(out);
      throw std::runtime_error("cannot copy band " + std::to_string(b) + " of " + src.string());
    }
  }
  GDALClose(in);
  GDALClose(out);
}

}  // namespace satsplat::testing
