// Fuzz target: the rpcm JSON RPC reader (io::RpcFromJson), the "rpc" object of a Sat-NeRF / rpcm metadata file.
// Input: any bytes; those that are not JSON are refused before the reader (the JSON parser is not ours to fuzz,
// the Sat-NeRF target covers the parse error's message).

#include <nlohmann/json.hpp>

#include "fuzz_target.h"
#include "io/satnerf_json.h"

namespace satsplat::fuzz {

bool FuzzRead(const std::string& bytes) {
  const nlohmann::json j = nlohmann::json::parse(bytes, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return false;
  return Accepts([&] { (void)io::RpcFromJson(j); });
}

std::vector<std::string> FuzzSeeds() {
  const auto image = io::ReadSatNerfJson(SATSPLAT_TEST_DATA_DIR "/JAX_068_001_RGB.json");
  return {io::RpcToJson(image.rpc).dump(1)};
}

}  // namespace satsplat::fuzz
