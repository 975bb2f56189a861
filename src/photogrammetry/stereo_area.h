#pragma once
// The stereo DSM of an area in UTM metres and its files: the DSM GeoTIFF, its count layer, a shaded-relief
// quicklook and a JSON report (docs/formats.md, "Stereo DSM"). `satsplat stereo` and the tile job's stereo stage
// both make their DSM here.

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "geo/frame.h"
#include "geo/utm_box.h"
#include "io/dataset.h"
#include "photogrammetry/stereo.h"

namespace satsplat::photogrammetry {

// Version of the report (`format` "satsplat-stereo-report").
inline constexpr int kStereoReportVersion = 1;

struct StereoArea {
  geo::UtmZone zone;
  geo::UtmBox area;       // edges on multiples of options.fusion.gsd_m (the grid of eval and mosaic)
  double lo = 0, hi = 0;  // ellipsoidal height range of the scene, metres
};

struct StereoDsm {
  StereoArea area;
  geo::TileFrame frame;  // origin at the area's centre (whole metres) and at height lo
  StereoResult result;
  double seconds = 0;
};

// The images' default height range (io::HeightRangeOf), with a warning naming `how_to_set` (the option that
// sets it) when the metadata had none and the range is the RPC offset's.
std::pair<double, double> DefaultStereoHeights(const std::vector<io::SatImage>& images,
                                               const std::string& how_to_set);

// Throws satsplat::Error for an empty area, one off the DSM grid, an empty height range, and what RunStereo
// refuses (fewer than 2 images over the area, no tie points, no pair within the angle range, ...).
StereoDsm RunStereoOverArea(const std::vector<io::SatImage>& images, const StereoArea& area,
                            const StereoOptions& options);

// The files of a stereo DSM at `dsm`: `<stem>_count.tif` and `<stem>.png` beside it, and the report when
// `report` is not empty.
struct StereoFiles {
  std::filesystem::path dsm, count, quicklook, report;
};
StereoFiles StereoFilesFor(const std::filesystem::path& dsm, const std::filesystem::path& report = {});

// Writes the files (each atomically; the report last, so a report names files that are complete).
void WriteStereoDsm(const StereoDsm& dsm, const StereoFiles& files);

}  // namespace satsplat::photogrammetry
