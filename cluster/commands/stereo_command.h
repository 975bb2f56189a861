#pragma once
// `satsplat stereo` as a function, for the command and for `satsplat demo`.

#include <string>

namespace satsplat::cli {

struct StereoArgs {
  std::string dataset, out, aoi, heights, json;  // aoi "E0,N0,E1,N1", heights "LO,HI" ("" = the metadata's)
  int epsg = 0;                                  // 0: the zone of the images' centre
  int max_pairs = 10;                            // photogrammetry::kDefaultMaxPairs
  double gsd = 0.5;
};

struct StereoSummary {
  double completeness = 0;  // measured cells before filling
  int pairs = 0;
};

// Writes the DSM, its count layer and (when args.json is set) the report; prints one summary line. Throws
// satsplat::Error on bad input.
StereoSummary RunStereoCommand(const StereoArgs& args);

}  // namespace satsplat::cli
