#pragma once
// A dataset delivered as DIMAP v2 products (io/dimap.h), for the tests of the readers and of the stages on real
// delivery formats: every image of a dataset becomes a product folder OUT/IMG_<name>/ with lossless JPEG 2000
// tiles, its RPC document and its product document. A colour image is written as a Pleiades multispectral product
// is, blue, green, red in file order (B0, B1, B2) with red, green, blue displayed from B2, B1, B0, so that reading
// it back gives the same visible picture only when the display order is honoured. DIMAP documents carry no
// altitude bounds: the images' own go to the delivery's metadata sidecar (io::kMetadataSidecarName), as a user
// would give them.

#include <filesystem>
#include <nlohmann/json.hpp>

#include "io/dataset.h"
#include "io/dimap.h"
#include "io/raster.h"
#include "util/atomic_file.h"

namespace satsplat::testing {

inline void WriteAsDimapDelivery(const io::Dataset& ds, const std::filesystem::path& out, int tile_size) {
  nlohmann::json sidecar = {{"format", io::kMetadataSidecarFormat},
                            {"version", io::kMetadataSidecarVersion},
                            {"images", nlohmann::json::object()}};
  for (const io::SatImage& im : ds.images) {
    const io::RasterFile f(im.image_path);
    const std::vector<int> visible = f.VisibleBands();
    io::Image img = f.Read(visible);
    io::DimapWriteOptions o;
    o.product = im.name;
    o.tile_size = tile_size;
    o.type = f.sample_type() == io::SampleType::kByte ? io::SampleType::kByte : io::SampleType::kUInt16;
    o.nbits = o.type == io::SampleType::kByte ? 8 : 16;
    o.acquisition_time = im.acquisition_time;
    o.sun_azimuth_deg = im.sun_azimuth_deg;
    o.sun_elevation_deg = im.sun_elevation_deg;
    if (img.bands == 3) {
      io::Image bgr(img.width, img.height, 3);
      for (int b = 0; b < 3; ++b) std::copy_n(img.plane(2 - b), std::size_t(img.width) * img.height, bgr.plane(b));
      img = std::move(bgr);
      o.band_ids = {"B0", "B1", "B2"};
      o.display_rgb = std::array<std::string, 3>{"B2", "B1", "B0"};
    }
    io::WriteDimapProduct(out / ("IMG_" + im.name), img, im.rpc, o);
    if (im.min_alt_m && im.max_alt_m) {
      sidecar["images"][im.name] = {{"min_alt_m", *im.min_alt_m}, {"max_alt_m", *im.max_alt_m}};
    }
  }
  if (!sidecar["images"].empty()) WriteTextAtomically(out / io::kMetadataSidecarName, sidecar.dump(1));
}

}  // namespace satsplat::testing
