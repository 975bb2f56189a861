// Fuzz target: the Sat-NeRF metadata reader (io::ReadSatNerfJson), one JSON file per image of a dataset.

#include "fuzz_target.h"
#include "io/satnerf_json.h"

namespace satsplat::fuzz {

bool FuzzRead(const std::string& bytes) {
  const auto path = InputFile(bytes, ".json");
  return Accepts([&] { (void)io::ReadSatNerfJson(path); });
}

std::vector<std::string> FuzzSeeds() { return {ReadBytes(SATSPLAT_TEST_DATA_DIR "/JAX_068_001_RGB.json")}; }

}  // namespace satsplat::fuzz
