#pragma once
// The real DFC2019 fixture (tests/data/JAX_068_001_RGB.json, BSD-2 from rpcm) for geometry tests.

#include <string>

#include "io/satnerf_json.h"

namespace satsplat::testing {

inline std::string JaxFixturePath() { return std::string(SATSPLAT_TEST_DATA_DIR) + "/JAX_068_001_RGB.json"; }
inline io::SatImage JaxFixture() { return io::ReadSatNerfJson(JaxFixturePath()); }

}  // namespace satsplat::testing
