#pragma once
// A synthetic scene for the suites that run jobs on one (link satsplat::synth to use this header).

#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <string>

#include "synth/synth.h"
#include "test_util.h"

namespace satsplat::testing {

struct SynthScene {
  std::filesystem::path dir;       // the DFC2019-layout dataset
  std::filesystem::path init_dsm;  // init/<AOI>_DSM_init.tif, the degraded DSM the jobs start from
  std::string aoi;
};

// `satsplat synth --preset <preset> --seed <seed>` into <tmp>/satsplat_<suite>_<preset>_<seed>_<pid>/<preset>
// (made afresh; the folder above it is free for the suite's other files). Per process, since ctest runs the
// tests of one binary in parallel processes: call it once from a function-local static. `rpc_bias_px` > 0 offsets
// each image's RPC by that many pixels (`satsplat synth --rpc-bias-px`; the truth is in synth_truth.json).
inline SynthScene MakeSynthScene(const std::string& suite, const std::string& preset, std::uint64_t seed,
                                 double rpc_bias_px = 0) {
  const std::string bias = rpc_bias_px > 0 ? "_bias" + std::to_string(rpc_bias_px) : "";
  const std::filesystem::path root =
      FreshDir(suite, preset + "_" + std::to_string(seed) + bias + "_" + std::to_string(::getpid()));
  synth::SynthOptions o;
  o.preset = preset;
  o.seed = seed;
  o.rpc_bias_px = rpc_bias_px;
  o.out = root / preset;
  const synth::SynthSummary r = synth::Synthesize(o);
  return {o.out, o.out / "init" / (r.aoi + "_DSM_init.tif"), r.aoi};
}

}  // namespace satsplat::testing
