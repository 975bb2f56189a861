#include "io/dimap.h"

#include <cpl_conv.h>
#include <cpl_error.h>
#include <cpl_minixml.h>
#include <cpl_string.h>
#include <fmt/format.h>
#include <gdal_priv.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <memory>

#include "util/atomic_file.h"
#include "util/error.h"

namespace satsplat::io {
namespace fs = std::filesystem;

namespace {

struct XmlDeleter {
  void operator()(CPLXMLNode* n) const { CPLDestroyXMLNode(n); }
};
using XmlTree = std::unique_ptr<CPLXMLNode, XmlDeleter>;

std::string Upper(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return char(std::toupper(c)); });
  return s;
}

std::string Trimmed(const char* s) {
  std::string t = s ? s : "";
  const auto b = t.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  return t.substr(b, t.find_last_not_of(" \t\r\n") - b + 1);
}

// The element's text ("" when absent).
std::string Text(const CPLXMLNode* node, const char* path) {
  return Trimmed(CPLGetXMLValue(const_cast<CPLXMLNode*>(node), path, ""));
}

std::optional<double> Number(const CPLXMLNode* node, const char* path, const fs::path& file) {
  const std::string s = Text(node, path);
  if (s.empty()) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || !std::isfinite(v)) FailFile(file.string(), "{} is not a number: '{}'", path, s);
  return v;
}

// The children of `parent` named `name`.
std::vector<const CPLXMLNode*> Children(const CPLXMLNode* parent, const char* name) {
  std::vector<const CPLXMLNode*> out;
  if (!parent) return out;
  for (const CPLXMLNode* c = parent->psChild; c; c = c->psNext) {
    if (c->eType == CXT_Element && EQUAL(c->pszValue, name)) out.push_back(c);
  }
  return out;
}

// The acquisition time and sun of the scene: Geometric_Data.Use_Area.Located_Geometric_Values of the centre
// (LOCATION_TYPE Center), else the first one given.
void ReadLocatedValues(const CPLXMLNode* doc, const fs::path& file, DimapDocument* d) {
  const CPLXMLNode* area = CPLGetXMLNode(const_cast<CPLXMLNode*>(doc), "Geometric_Data.Use_Area");
  const std::vector<const CPLXMLNode*> located = Children(area, "Located_Geometric_Values");
  if (located.empty()) return;
  const CPLXMLNode* pick = located.front();
  for (const CPLXMLNode* l : located) {
    if (Upper(Text(l, "LOCATION_TYPE")) == "CENTER") {
      pick = l;
      break;
    }
  }
  d->sun_azimuth_deg = Number(pick, "Solar_Incidences.SUN_AZIMUTH", file);
  d->sun_elevation_deg = Number(pick, "Solar_Incidences.SUN_ELEVATION", file);
  if (const std::string t = Text(pick, "TIME"); !t.empty()) {
    d->acquisition_time = ParseUtcTime(t);
    if (!d->acquisition_time) FailFile(file.string(), "the scene centre's TIME is not a UTC time: '{}'", t);
  }
}

}  // namespace

bool IsDimapDocumentName(const fs::path& path) {
  const std::string n = Upper(path.filename().string());
  return n.size() > 8 && n.rfind("DIM_", 0) == 0 && n.substr(n.size() - 4) == ".XML";
}

std::optional<std::vector<int>> DimapDocument::VisibleBands() const {
  if (!display_rgb || band_ids.empty()) return std::nullopt;
  std::vector<int> out;
  for (const std::string& id : *display_rgb) {
    const auto it = std::find(band_ids.begin(), band_ids.end(), id);
    if (it == band_ids.end()) return std::nullopt;
    out.push_back(int(it - band_ids.begin()) + 1);
  }
  return out;
}

DimapDocument ReadDimapDocument(const fs::path& path) {
  const std::string text = ReadTextFile(path);
  CPLErrorReset();
  XmlTree tree(CPLParseXMLString(text.c_str()));
  if (!tree) FailFile(path.string(), "is not XML: {}", Trimmed(CPLGetLastErrorMsg()));
  const CPLXMLNode* doc = CPLGetXMLNode(tree.get(), "=Dimap_Document");
  if (!doc) doc = CPLGetXMLNode(tree.get(), "=PHR_DIMAP_Document");
  if (!doc) FailFile(path.string(), "is not a DIMAP document (no Dimap_Document element)");
  const CPLXMLNode* raster = CPLGetXMLNode(const_cast<CPLXMLNode*>(doc), "Raster_Data");
  if (!raster) {
    FailFile(path.string(),
             "is a DIMAP document without Raster_Data: not a product document (a volume's VOL_*.XML or a "
             "strip's STRIP_*.XML); give the folder holding the DIM_*.XML");
  }
  DimapDocument d;
  d.path = path;
  d.product = path.stem().string().substr(4);
  const auto size = [&](const char* key) {
    const std::optional<double> v = Number(raster, key, path);
    if (!v || *v < 1 || *v > 1e7 || *v != std::floor(*v)) {
      FailFile(path.string(), "Raster_Data.{} is missing or not a positive whole number", key);
    }
    return int(*v);
  };
  d.width = size("Raster_Dimensions.NCOLS");
  d.height = size("Raster_Dimensions.NROWS");
  d.bands = size("Raster_Dimensions.NBANDS");
  d.spectral_processing = Text(doc, "Processing_Information.Product_Settings.SPECTRAL_PROCESSING");
  for (const CPLXMLNode* files :
       Children(CPLGetXMLNode(const_cast<CPLXMLNode*>(raster), "Data_Access"), "Data_Files")) {
    for (const CPLXMLNode* f : Children(files, "Data_File")) {
      const std::string href = Text(f, "DATA_FILE_PATH.href");
      if (!href.empty()) d.data_files.push_back(path.parent_path() / href);
    }
  }
  if (d.data_files.empty()) {
    if (const std::string href = Text(raster, "Data_Access.Data_File.DATA_FILE_PATH.href"); !href.empty()) {
      d.data_files.push_back(path.parent_path() / href);
    }
  }
  // The bands in file order: the instrument calibration lists one entry per band of the file.
  const CPLXMLNode* measurements =
      CPLGetXMLNode(const_cast<CPLXMLNode*>(doc),
                    "Radiometric_Data.Radiometric_Calibration.Instrument_Calibration.Band_Measurement_List");
  for (const char* kind : {"Band_Spectral_Range", "Band_Radiance"}) {
    if (!d.band_ids.empty()) break;
    for (const CPLXMLNode* b : Children(measurements, kind)) d.band_ids.push_back(Text(b, "BAND_ID"));
  }
  if (int(d.band_ids.size()) != d.bands) d.band_ids.clear();
  const CPLXMLNode* order = CPLGetXMLNode(const_cast<CPLXMLNode*>(raster), "Raster_Display.Band_Display_Order");
  if (order) {
    const std::array<std::string, 3> rgb{Text(order, "RED_CHANNEL"), Text(order, "GREEN_CHANNEL"),
                                         Text(order, "BLUE_CHANNEL")};
    if (!rgb[0].empty() && !rgb[1].empty() && !rgb[2].empty()) d.display_rgb = rgb;
  }
  for (const CPLXMLNode* c : Children(
           CPLGetXMLNode(const_cast<CPLXMLNode*>(doc), "Geoposition.Geoposition_Models.Rational_Function_Model"),
           "Component")) {
    if (Upper(Text(c, "COMPONENT_TITLE")) == "RPC MODEL") {
      if (const std::string href = Text(c, "COMPONENT_PATH.href"); !href.empty()) {
        d.rpc_file = path.parent_path() / href;
      }
      break;
    }
  }
  ReadLocatedValues(doc, path, &d);
  if (!d.acquisition_time) {
    const std::string date = Text(doc, "Dataset_Sources.Source_Identification.Strip_Source.IMAGING_DATE");
    std::string time = Text(doc, "Dataset_Sources.Source_Identification.Strip_Source.IMAGING_TIME");
    if (!date.empty()) {
      if (time.empty()) time = "00:00:00Z";
      d.acquisition_time = ParseUtcTime(date + "T" + time);
      if (!d.acquisition_time) {
        FailFile(path.string(), "the strip's IMAGING_DATE and IMAGING_TIME are not a UTC time: '{}T{}'", date,
                 time);
      }
    }
  }
  return d;
}

namespace {

std::string Coefficients(const char* name, const geo::RpcPolynomial& c) {
  std::string s;
  for (std::size_t i = 0; i < c.size(); ++i)
    s += fmt::format("      <{0}_{1}>{2:.17g}</{0}_{1}>\n", name, i + 1, c[i]);
  return s;
}

// Pleiades' RPC document: the inverse (ground to image) model and its normalisation, pixel centres 1-based.
std::string RpcDocument(const geo::RpcModel& r) {
  std::string s =
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Dimap_Document>\n <Rational_Function_Model>\n  <Global_RFM>\n"
      "   <Inverse_Model>\n";
  s += Coefficients("SAMP_NUM_COEFF", r.col_num) + Coefficients("SAMP_DEN_COEFF", r.col_den) +
       Coefficients("LINE_NUM_COEFF", r.row_num) + Coefficients("LINE_DEN_COEFF", r.row_den);
  s += "   </Inverse_Model>\n   <RFM_Validity>\n";
  const auto item = [&](const char* k, double v) { s += fmt::format("    <{0}>{1:.17g}</{0}>\n", k, v); };
  item("LONG_SCALE", r.lon_scale);
  item("LONG_OFF", r.lon_offset);
  item("LAT_SCALE", r.lat_scale);
  item("LAT_OFF", r.lat_offset);
  item("HEIGHT_SCALE", r.alt_scale);
  item("HEIGHT_OFF", r.alt_offset);
  item("SAMP_SCALE", r.col_scale);
  item("SAMP_OFF", r.col_offset + 1.0);
  item("LINE_SCALE", r.row_scale);
  item("LINE_OFF", r.row_offset + 1.0);
  s += "   </RFM_Validity>\n  </Global_RFM>\n </Rational_Function_Model>\n</Dimap_Document>\n";
  return s;
}

void WriteJp2Tile(const fs::path& path, const Image& image, int col0, int row0, int w, int h,
                  const DimapWriteOptions& o) {
  InitGdal();
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDriver* jp2 = GetGDALDriverManager()->GetDriverByName("JP2OpenJPEG");
  if (!mem || !jp2) FailFile(path.string(), "GDAL has no MEM or JP2OpenJPEG driver");
  const GDALDataType type = o.type == SampleType::kByte ? GDT_Byte : GDT_UInt16;
  SATSPLAT_CHECK(o.type == SampleType::kByte || o.type == SampleType::kUInt16,
                 "DIMAP tiles are 8- or 16-bit unsigned");
  std::unique_ptr<GDALDataset> src(mem->Create("", w, h, image.bands, type, nullptr));
  const double hi = o.type == SampleType::kByte ? 255.0 : double((1 << o.nbits) - 1);
  std::vector<float> row(std::size_t(w) * h);
  for (int b = 0; b < image.bands; ++b) {
    for (int r = 0; r < h; ++r) {
      for (int c = 0; c < w; ++c) {
        row[std::size_t(r) * w + c] =
            float(std::clamp(std::round(double(image.at(b, row0 + r, col0 + c))), 0.0, hi));
      }
    }
    if (src->GetRasterBand(b + 1)->RasterIO(GF_Write, 0, 0, w, h, row.data(), w, h, GDT_Float32, 0, 0, nullptr) !=
        CE_None) {
      FailFile(path.string(), "cannot fill the tile in memory");
    }
  }
  WriteAtomically(path, [&](const fs::path& tmp) {
    char** co = nullptr;
    co = CSLSetNameValue(co, "REVERSIBLE", "YES");
    co = CSLSetNameValue(co, "QUALITY", "100");
    co = CSLSetNameValue(co, "GMLJP2", "NO");
    co = CSLSetNameValue(co, "GeoJP2", "NO");
    if (o.type == SampleType::kUInt16 && o.nbits != 16)
      co = CSLSetNameValue(co, "NBITS", std::to_string(o.nbits).c_str());
    CPLErrorReset();
    std::unique_ptr<GDALDataset> out(jp2->CreateCopy(tmp.c_str(), src.get(), TRUE, co, nullptr, nullptr));
    CSLDestroy(co);
    if (!out) FailFile(path.string(), "cannot write JPEG 2000: {}", Trimmed(CPLGetLastErrorMsg()));
  });
}

}  // namespace

fs::path WriteDimapProduct(const fs::path& folder, const Image& image, const geo::RpcModel& rpc,
                           const DimapWriteOptions& o) {
  SATSPLAT_CHECK(image.width > 0 && image.height > 0 && image.bands > 0, "empty image for {}", folder.string());
  SATSPLAT_CHECK(o.tile_size > 0, "tile size must be positive");
  std::vector<std::string> ids = o.band_ids;
  if (ids.empty()) {
    if (image.bands == 1) ids.push_back("P");
    for (int b = 0; ids.size() < std::size_t(image.bands); ++b) ids.push_back(fmt::format("B{}", b));
  }
  SATSPLAT_CHECK(int(ids.size()) == image.bands, "{} band ids for {} bands", ids.size(), image.bands);
  std::error_code ec;
  fs::create_directories(folder, ec);
  if (ec) FailFile(folder.string(), "cannot create folder: {}", ec.message());
  const int tiles_c = (image.width + o.tile_size - 1) / o.tile_size;
  const int tiles_r = (image.height + o.tile_size - 1) / o.tile_size;
  std::string files;
  for (int tr = 0; tr < tiles_r; ++tr) {
    for (int tc = 0; tc < tiles_c; ++tc) {
      const std::string name = fmt::format("IMG_{}_R{}C{}.JP2", o.product, tr + 1, tc + 1);
      const int c0 = tc * o.tile_size, r0 = tr * o.tile_size;
      WriteJp2Tile(folder / name, image, c0, r0, std::min(o.tile_size, image.width - c0),
                   std::min(o.tile_size, image.height - r0), o);
      files +=
          fmt::format("     <Data_File tile_R=\"{}\" tile_C=\"{}\"><DATA_FILE_PATH href=\"{}\"/></Data_File>\n",
                      tr + 1, tc + 1, name);
    }
  }
  const std::string rpc_name = fmt::format("RPC_{}.XML", o.product);
  WriteTextAtomically(folder / rpc_name, RpcDocument(rpc));

  std::string bands;
  for (const std::string& id : ids)
    bands += fmt::format("      <Band_Spectral_Range><BAND_ID>{}</BAND_ID></Band_Spectral_Range>\n", id);
  std::string display;
  if (o.display_rgb) {
    display = fmt::format(
        "   <Raster_Display><Band_Display_Order><RED_CHANNEL>{}</RED_CHANNEL><GREEN_CHANNEL>{}</GREEN_CHANNEL>"
        "<BLUE_CHANNEL>{}</BLUE_CHANNEL></Band_Display_Order></Raster_Display>\n",
        (*o.display_rgb)[0], (*o.display_rgb)[1], (*o.display_rgb)[2]);
  }
  std::string located;
  if (o.acquisition_time || o.sun_azimuth_deg || o.sun_elevation_deg) {
    located = "  <Use_Area>\n   <Located_Geometric_Values>\n    <LOCATION_TYPE>Center</LOCATION_TYPE>\n";
    if (o.acquisition_time) located += fmt::format("    <TIME>{}</TIME>\n", o.acquisition_time->Iso8601());
    located += "    <Solar_Incidences>\n";
    if (o.sun_azimuth_deg)
      located += fmt::format("     <SUN_AZIMUTH unit=\"deg\">{:.6f}</SUN_AZIMUTH>\n", *o.sun_azimuth_deg);
    if (o.sun_elevation_deg) {
      located += fmt::format("     <SUN_ELEVATION unit=\"deg\">{:.6f}</SUN_ELEVATION>\n", *o.sun_elevation_deg);
    }
    located += "    </Solar_Incidences>\n   </Located_Geometric_Values>\n  </Use_Area>\n";
  }
  std::string strip;
  if (o.acquisition_time) {
    const std::string iso = o.acquisition_time->Iso8601();
    strip = fmt::format("    <IMAGING_DATE>{}</IMAGING_DATE><IMAGING_TIME>{}</IMAGING_TIME>\n", iso.substr(0, 10),
                        iso.substr(11));
  }
  const std::string spectral = image.bands == 1 ? "P" : "MS";
  const std::string dim = fmt::format(
      "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n"
      "<Dimap_Document>\n"
      " <Metadata_Identification><METADATA_FORMAT version=\"2.0\">DIMAP</METADATA_FORMAT>"
      "<METADATA_PROFILE>PHR_SENSOR</METADATA_PROFILE></Metadata_Identification>\n"
      " <Dataset_Identification><DATASET_NAME>DS_{0}</DATASET_NAME></Dataset_Identification>\n"
      " <Dataset_Sources>\n  <Source_Identification>\n   <SOURCE_TYPE>Strip_Source</SOURCE_TYPE>\n"
      "   <Strip_Source>\n    <MISSION>PHR</MISSION><MISSION_INDEX>1A</MISSION_INDEX>\n{1}   </Strip_Source>\n"
      "  </Source_Identification>\n </Dataset_Sources>\n"
      " <Processing_Information><Product_Settings><SPECTRAL_PROCESSING>{2}</SPECTRAL_PROCESSING>"
      "</Product_Settings></Processing_Information>\n"
      " <Raster_Data>\n"
      "  <Data_Access>\n   <DATA_FILE_FORMAT version=\"1.0\">image/jp2</DATA_FILE_FORMAT>\n   <Data_Files>\n{3}"
      "   </Data_Files>\n  </Data_Access>\n"
      "  <Raster_Dimensions>\n   <NROWS>{4}</NROWS><NCOLS>{5}</NCOLS><NBANDS>{6}</NBANDS>\n"
      "   <Tile_Set><NTILES>{7}</NTILES><Regular_Tiling><NTILES_SIZE nrows=\"{8}\" ncols=\"{8}\"/>"
      "<NTILES_COUNT ntiles_R=\"{9}\" ntiles_C=\"{10}\"/><OVERLAP_ROW>0</OVERLAP_ROW><OVERLAP_COL>0</OVERLAP_COL>"
      "</Regular_Tiling></Tile_Set>\n  </Raster_Dimensions>\n"
      "  "
      "<Raster_Encoding><DATA_TYPE>INTEGER</DATA_TYPE><NBITS>{11}</NBITS><SIGN>UNSIGNED</SIGN></Raster_Encoding>\n"
      "{12} </Raster_Data>\n"
      " <Geoposition><Geoposition_Models><Rational_Function_Model><Component><COMPONENT_TITLE>RPC Model"
      "</COMPONENT_TITLE><COMPONENT_TYPE>DIMAP</COMPONENT_TYPE><COMPONENT_PATH href=\"{13}\"/></Component>"
      "</Rational_Function_Model></Geoposition_Models></Geoposition>\n"
      " <Geometric_Data>\n{14} </Geometric_Data>\n"
      " <Radiometric_Data><Radiometric_Calibration><Instrument_Calibration><Band_Measurement_List>\n{15}"
      "     </Band_Measurement_List></Instrument_Calibration></Radiometric_Calibration></Radiometric_Data>\n"
      "</Dimap_Document>\n",
      o.product, strip, spectral, files, image.height, image.width, image.bands, tiles_r * tiles_c, o.tile_size,
      tiles_r, tiles_c, o.type == SampleType::kByte ? 8 : o.nbits, display, rpc_name, located, bands);
  const fs::path dim_path = folder / fmt::format("DIM_{}.XML", o.product);
  WriteTextAtomically(dim_path, dim);
  return dim_path;
}

}  // namespace satsplat::io
