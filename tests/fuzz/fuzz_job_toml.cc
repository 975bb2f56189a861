// Fuzz target: the tile job's configuration reader (jobs::LoadJobConfig), the TOML of `--config` and of every
// job folder's job.toml (read back on a resume).

#include "fuzz_target.h"
#include "jobs/config.h"

namespace satsplat::fuzz {

bool FuzzRead(const std::string& bytes) {
  const auto path = InputFile(bytes, ".toml");
  return Accepts([&] { (void)jobs::LoadJobConfig(path, {}); });
}

std::vector<std::string> FuzzSeeds() {
  return {
      "[job]\nstages = \"stereo,views,initialise,optimise,refine,export\"\nseed = 3\n",
      "[optimise]\niterations = 200\nshadows = false\n[optimise.lr]\nrotations = 0.0\n"
      "[optimise.weights]\ndepth = 0.05\n[refine]\nenabled = false\n",
      "[stereo]\nmax_pairs = 4\ngsd_m = 0.5\nheights_lo_m = -10.0\nheights_hi_m = 60.0\n"
      "[export]\nfill_holes = true\n",
  };
}

}  // namespace satsplat::fuzz
