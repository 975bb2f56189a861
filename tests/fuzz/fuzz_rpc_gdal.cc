// Fuzz target: the RPC reader of GDAL's "RPC" metadata domain (geo::RpcModel::FromGdalMetadata), as a GeoTIFF's
// RPC tag or an _RPC.TXT sidecar reaches it. Input: KEY=VALUE lines. An accepted model is also projected and
// localised at its own offsets, where a degenerate model must fail with satsplat::Error, not crash.

#include <Eigen/Core>
#include <map>
#include <sstream>

#include "fuzz_target.h"
#include "geo/rpc.h"
#include "io/satnerf_json.h"

namespace satsplat::fuzz {

bool FuzzRead(const std::string& bytes) {
  std::map<std::string, std::string> md;
  std::istringstream in(bytes);
  for (std::string line; std::getline(in, line);) {
    const auto eq = line.find('=');
    if (eq != std::string::npos) md[line.substr(0, eq)] = line.substr(eq + 1);
  }
  return Accepts([&] {
    const geo::RpcModel rpc = geo::RpcModel::FromGdalMetadata(md);
    const Eigen::Vector2d px = rpc.Project({rpc.lon_offset, rpc.lat_offset, rpc.alt_offset});
    (void)rpc.Localize(px, rpc.alt_offset);
  });
}

std::vector<std::string> FuzzSeeds() {
  const auto image = io::ReadSatNerfJson(SATSPLAT_TEST_DATA_DIR "/JAX_068_001_RGB.json");
  std::string lines;
  for (const auto& [key, value] : image.rpc.ToGdalMetadata()) lines += key + "=" + value + "\n";
  return {lines};
}

}  // namespace satsplat::fuzz
