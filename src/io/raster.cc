#include "io/raster.h"

#include <cpl_conv.h>
#include <cpl_error.h>
#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <cmath>
#include <mutex>

#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace fs = std::filesystem;

namespace {

void CloseDataset(GDALDataset* ds) {
  if (ds) GDALClose(GDALDataset::ToHandle(ds));
}

std::string LastGdalError() {
  const char* msg = CPLGetLastErrorMsg();
  std::string s = msg && *msg ? msg : "unknown GDAL error";
  // One line: GDAL messages sometimes carry newlines.
  std::replace(s.begin(), s.end(), '\n', ' ');
  return s;
}

GDALDataType ToGdal(SampleType t) {
  switch (t) {
    case SampleType::kByte: return GDT_Byte;
    case SampleType::kUInt16: return GDT_UInt16;
    case SampleType::kInt16: return GDT_Int16;
    case SampleType::kFloat64: return GDT_Float64;
    default: return GDT_Float32;
  }
}

}  // namespace

void InitGdal() {
  static std::once_flag once;
  std::call_once(once, [] {
    GDALAllRegister();
    CPLSetErrorHandler(CPLQuietErrorHandler);
  });
}

RasterFile::RasterFile(const fs::path& path) : path_(path), ds_(nullptr, CloseDataset) {
  InitGdal();
  std::error_code ec;
  if (!fs::exists(path, ec)) FailFile(path.string(), "no such file");
  if (fs::is_directory(path, ec)) FailFile(path.string(), "is a directory, expected a raster file");
  CPLErrorReset();
  ds_.reset(GDALDataset::FromHandle(GDALOpen(path.c_str(), GA_ReadOnly)));
  if (!ds_) FailFile(path.string(), "cannot open as a raster: {}", LastGdalError());
  if (ds_->GetRasterCount() < 1) FailFile(path.string(), "has no raster bands");
}

RasterFile::~RasterFile() = default;
RasterFile::RasterFile(RasterFile&&) noexcept = default;
RasterFile& RasterFile::operator=(RasterFile&&) noexcept = default;

int RasterFile::width() const { return ds_->GetRasterXSize(); }
int RasterFile::height() const { return ds_->GetRasterYSize(); }
int RasterFile::bands() const { return ds_->GetRasterCount(); }

SampleType RasterFile::sample_type() const {
  switch (ds_->GetRasterBand(1)->GetRasterDataType()) {
    case GDT_Byte: return SampleType::kByte;
    case GDT_UInt16: return SampleType::kUInt16;
    case GDT_Int16: return SampleType::kInt16;
    case GDT_Float32: return SampleType::kFloat32;
    case GDT_Float64: return SampleType::kFloat64;
    default: return SampleType::kOther;
  }
}

int RasterFile::bits_per_sample() const {
  const char* nbits = ds_->GetRasterBand(1)->GetMetadataItem("NBITS", "IMAGE_STRUCTURE");
  if (nbits) return std::atoi(nbits);
  return GDALGetDataTypeSizeBits(ds_->GetRasterBand(1)->GetRasterDataType());
}

std::optional<double> RasterFile::nodata() const {
  int has = 0;
  const double v = ds_->GetRasterBand(1)->GetNoDataValue(&has);
  if (!has) return std::nullopt;
  return v;
}

std::optional<GeoReference> RasterFile::georeference() const {
  GeoReference g;
  if (ds_->GetGeoTransform(g.geotransform.data()) != CE_None) return std::nullopt;
  if (const OGRSpatialReference* srs = ds_->GetSpatialRef()) {
    char* wkt = nullptr;
    srs->exportToWkt(&wkt);
    if (wkt) g.wkt = wkt;
    CPLFree(wkt);
    OGRSpatialReference copy(*srs);
    copy.AutoIdentifyEPSG();
    if (const char* code = copy.GetAuthorityCode(nullptr)) g.epsg = std::atoi(code);
  }
  return g;
}

std::map<std::string, std::string> RasterFile::Metadata(const std::string& domain) const {
  std::map<std::string, std::string> out;
  char** md = ds_->GetMetadata(domain.empty() ? nullptr : domain.c_str());
  for (int i = 0; md && md[i]; ++i) {
    char* key = nullptr;
    const char* value = CPLParseNameValue(md[i], &key);
    if (key) {
      out[key] = value ? value : "";
      CPLFree(key);
    }
  }
  return out;
}

bool RasterFile::HasRpc() const { return !Metadata("RPC").empty(); }

geo::RpcModel RasterFile::ReadRpc() const {
  const auto md = Metadata("RPC");
  if (md.empty()) FailFile(path_.string(), "has no RPC metadata");
  try {
    return geo::RpcModel::FromGdalMetadata(md);
  } catch (const Error& e) {
    FailFile(path_.string(), "{}", e.what());
  }
}

Image RasterFile::Read(const std::vector<int>& band_list) const {
  std::vector<int> bl = band_list;
  if (bl.empty()) {
    for (int b = 1; b <= bands(); ++b) bl.push_back(b);
  }
  Image img(width(), height(), static_cast<int>(bl.size()));
  CPLErrorReset();
  for (std::size_t i = 0; i < bl.size(); ++i) {
    SATSPLAT_CHECK(bl[i] >= 1 && bl[i] <= bands(), "band {} out of range for {}", bl[i], path_.string());
    if (ds_->GetRasterBand(bl[i])->RasterIO(GF_Read, 0, 0, img.width, img.height, img.plane(static_cast<int>(i)),
                                            img.width, img.height, GDT_Float32, 0, 0, nullptr) != CE_None) {
      FailFile(path_.string(), "cannot read band {}: {}", bl[i], LastGdalError());
    }
  }
  return img;
}

void RasterFile::CheckReadable() const {
  std::vector<float> row(static_cast<std::size_t>(width()));
  CPLErrorReset();
  for (int b = 1; b <= bands(); ++b) {
    for (int r : {0, height() - 1}) {
      if (ds_->GetRasterBand(b)->RasterIO(GF_Read, 0, r, width(), 1, row.data(), width(), 1, GDT_Float32, 0, 0,
                                          nullptr) != CE_None) {
        FailFile(path_.string(), "pixel data cannot be read (truncated or corrupt file?): {}", LastGdalError());
      }
    }
  }
}

void WriteGeoTiff(const fs::path& path, const Image& image, const GeoTiffOptions& options) {
  InitGdal();
  SATSPLAT_CHECK(image.width > 0 && image.height > 0 && image.bands > 0, "empty image for {}", path.string());
  GDALDriver* drv = GetGDALDriverManager()->GetDriverByName("GTiff");
  if (!drv) FailFile(path.string(), "GDAL has no GTiff driver");
  WriteAtomically(path, [&](const fs::path& tmp) {
    char** co = nullptr;
    co = CSLSetNameValue(co, "TILED", "YES");
    co = CSLSetNameValue(co, "BLOCKXSIZE", "256");
    co = CSLSetNameValue(co, "BLOCKYSIZE", "256");
    if (options.compress) {
      co = CSLSetNameValue(co, "COMPRESS", "DEFLATE");
      const bool is_float = options.type == SampleType::kFloat32 || options.type == SampleType::kFloat64;
      co = CSLSetNameValue(co, "PREDICTOR", is_float ? "3" : "2");
    }
    if (image.bands > 1) co = CSLSetNameValue(co, "INTERLEAVE", "PIXEL");
    CPLErrorReset();
    std::unique_ptr<GDALDataset, void (*)(GDALDataset*)> ds(
        drv->Create(tmp.c_str(), image.width, image.height, image.bands, ToGdal(options.type), co), CloseDataset);
    CSLDestroy(co);
    if (!ds) FailFile(path.string(), "cannot create GeoTIFF: {}", LastGdalError());
    if (options.georeference) {
      auto gt = options.georeference->geotransform;
      ds->SetGeoTransform(gt.data());
      OGRSpatialReference srs;
      const OGRErr err = options.georeference->epsg > 0
                             ? srs.importFromEPSG(options.georeference->epsg)
                             : srs.importFromWkt(options.georeference->wkt.c_str());
      if (err != OGRERR_NONE) FailFile(path.string(), "invalid CRS for GeoTIFF");
      ds->SetSpatialRef(&srs);
    }
    if (options.rpc) {
      char** md = nullptr;
      for (const auto& [k, v] : options.rpc->ToGdalMetadata()) md = CSLSetNameValue(md, k.c_str(), v.c_str());
      ds->SetMetadata(md, "RPC");
      CSLDestroy(md);
    }
    for (const auto& [k, v] : options.metadata) ds->SetMetadataItem(k.c_str(), v.c_str());
    const bool is_int = options.type == SampleType::kByte || options.type == SampleType::kUInt16 ||
                        options.type == SampleType::kInt16;
    const double lo = options.type == SampleType::kByte     ? 0
                      : options.type == SampleType::kUInt16 ? 0
                                                            : -32768;
    const double hi = options.type == SampleType::kByte ? 255 : options.type == SampleType::kUInt16 ? 65535 : 32767;
    std::vector<float> plane(static_cast<std::size_t>(image.width) * image.height);
    for (int b = 0; b < image.bands; ++b) {
      GDALRasterBand* band = ds->GetRasterBand(b + 1);
      if (options.nodata) band->SetNoDataValue(*options.nodata);
      const float* src = image.plane(b);
      if (is_int) {
        for (std::size_t i = 0; i < plane.size(); ++i) {
          plane[i] = static_cast<float>(std::clamp(std::round(double(src[i])), lo, hi));
        }
        src = plane.data();
      }
      if (band->RasterIO(GF_Write, 0, 0, image.width, image.height, const_cast<float*>(src), image.width,
                         image.height, GDT_Float32, 0, 0, nullptr) != CE_None) {
        FailFile(path.string(), "cannot write band {}: {}", b + 1, LastGdalError());
      }
    }
    ds->FlushCache();
    ds.reset();
    if (CPLGetLastErrorType() >= CE_Failure) FailFile(path.string(), "GeoTIFF write failed: {}", LastGdalError());
  });
}

}  // namespace satsplat::io
