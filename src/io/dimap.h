#pragma once
// Airbus DIMAP v2 deliveries: Pleiades 1A/1B, SPOT 6/7 and Pleiades Neo products as their providers ship them.
// One acquisition is one product document DIM_<product>.XML beside its RPC_<product>.XML and its image, which is
// cut into tiles IMG_<product>_R<r>C<c>.JP2 (or .TIF) of a regular grid. GDAL's DIMAP driver opens the document as
// one raster (a mosaic of the tiles) with the RPC of RPC_<product>.XML (Pleiades' 1-based pixel centres moved to
// the 0-based convention of every other RPC); this module reads what GDAL leaves in the XML: the acquisition time
// and sun of the scene centre, the order of the bands in the files and which of them are red, green and blue,
// and the list of tiles (checked to exist when the dataset is read, not hours later when a window reaches one).
//
// WriteDimapProduct writes such a product from an image and its RPC (lossless JPEG 2000 tiles): the synthetic
// scenes in the delivery format of the real ones, for the tests and for trying the readers.

#include <array>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "geo/rpc.h"
#include "io/raster.h"
#include "util/time.h"

namespace satsplat::io {

// Whether a file name is a DIMAP v2 product document: DIM_*.XML, any case.
bool IsDimapDocumentName(const std::filesystem::path& path);

struct DimapDocument {
  std::filesystem::path path;
  std::string product;  // the name after DIM_ and before .XML
  int width = 0, height = 0, bands = 0;
  std::string spectral_processing;                // P, MS, PMS, PMS-N, ... ("" when not given)
  std::vector<std::filesystem::path> data_files;  // the image's tiles (absolute or relative to the document)
  std::vector<std::string> band_ids;              // the bands in file order (P, B0, B1, ...), when listed
  // The band ids displayed as red, green and blue (Raster_Display.Band_Display_Order), when given.
  std::optional<std::array<std::string, 3>> display_rgb;
  std::filesystem::path rpc_file;           // the RPC model's document (empty when the product names none)
  std::optional<UtcTime> acquisition_time;  // of the scene centre, else the strip's imaging date and time
  std::optional<double> sun_azimuth_deg, sun_elevation_deg;  // at the scene centre

  // The 1-based bands of the visible picture in red, green, blue order, from band_ids and display_rgb; nullopt
  // when the document does not give both or names a band it does not list.
  std::optional<std::vector<int>> VisibleBands() const;
};

// Reads a product document. FileError naming the file when it is not XML, not a DIMAP v2 product document
// (Dimap_Document with Raster_Data), or gives no raster size.
DimapDocument ReadDimapDocument(const std::filesystem::path& path);

struct DimapWriteOptions {
  std::string product = "PHR1A_P_000000000000000_SEN_0000000-001";  // the product's name (files are named by it)
  SampleType type = SampleType::kUInt16;
  int nbits = 12;                     // Raster_Encoding.NBITS (Pleiades: 12 bits in 16-bit samples)
  int tile_size = 256;                // the tiles' side, pixels (real products: 16,384 or 20,000)
  std::vector<std::string> band_ids;  // file order; default P for 1 band, B0.. for more
  std::optional<std::array<std::string, 3>> display_rgb;
  std::optional<UtcTime> acquisition_time;
  std::optional<double> sun_azimuth_deg, sun_elevation_deg;
};

// Writes `image` with `rpc` (0-based pixel convention) as a DIMAP v2 product in `folder` (created): DIM_, RPC_
// and IMG_..._R<r>C<c>.JP2 tiles. Returns the document's path. Each file is written under a temporary name and
// renamed; the document comes last, so a folder without it holds no product.
std::filesystem::path WriteDimapProduct(const std::filesystem::path& folder, const Image& image,
                                        const geo::RpcModel& rpc, const DimapWriteOptions& options);

}  // namespace satsplat::io
