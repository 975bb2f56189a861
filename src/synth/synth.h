#pragma once
// `satsplat synth`: a benchmark scene with exact ground truth, written in the DFC2019 layout (and the
// Sat-NeRF layout beside it) so that every reader of satsplat and of the field reads it.
//
// OUT/<AOI>_<NNN>_RGB.tif      8-bit RGB, RPC (GDAL RPC tag), metadata ACQUISITION_TIME, SUN_AZIMUTH,
//                              SUN_ELEVATION (solar model at the site and time), MIN_ALT, MAX_ALT
// OUT/<AOI>_DSM.tif, .txt      truth DSM on a 0.5 m UTM grid; .txt = easting northing size gsd (lower left)
// OUT/<AOI>_CLS.tif            LAS classes 2 ground, 5 tree, 6 building, 9 water
// OUT/init/<AOI>_DSM_init.tif  photogrammetry-like DSM derived from the truth (synth/init_dsm.h)
// OUT/depth/<name>.tif        simulated monocular depth per image (float32, larger = further; synth/render.h)
// OUT/satnerf/*.json           Sat-NeRF JSONs (img -> ../<name>.tif), train.txt, test.txt
// OUT/synth_truth.json         the true cameras, conditions, RPC residuals and biases

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace satsplat::synth {

struct SynthOptions {
  std::string preset = "tiny";
  std::uint64_t seed = 1;
  std::filesystem::path out;
  double rpc_bias_px = 0;        // when > 0 each RPC is offset by this many pixels in a random direction
  bool mono_depth = true;        // write depth/<name>.tif, the simulated monocular depth prior of each image
  double site_lon_deg = -81.66;  // Jacksonville (DFC2019 JAX), UTM 17N
  double site_lat_deg = 30.35;
};

struct SynthImageInfo {
  std::string name;
  int width = 0, height = 0;
  double gsd_m = 0, off_nadir_deg = 0, view_azimuth_deg = 0;
  double sun_azimuth_deg = 0, sun_elevation_deg = 0;
  std::string acquisition_time;
  double rpc_rms_px = 0, rpc_max_px = 0;
  double bias_col_px = 0, bias_row_px = 0;
};

struct SynthSummary {
  std::string aoi;
  std::filesystem::path out;
  std::vector<SynthImageInfo> images;
  double seconds = 0;
};

// Builds the scene in a temporary folder beside `out`, then renames it to `out`. `out` must not exist or be
// an empty folder.
SynthSummary Synthesize(const SynthOptions& options);

}  // namespace satsplat::synth
