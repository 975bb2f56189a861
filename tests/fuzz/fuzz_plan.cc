// Fuzz target: the plan reader (tiling::ReadPlan), the file `satsplat run` and every MPI rank read.

#include "fuzz_target.h"
#include "tiling/plan.h"

namespace satsplat::fuzz {

bool FuzzRead(const std::string& bytes) {
  const auto path = InputFile(bytes, ".json");
  return Accepts([&] { (void)tiling::ReadPlan(path); });
}

std::vector<std::string> FuzzSeeds() {
  // A 2 x 1 plan in UTM 17N with one flagged tile, through the writer.
  tiling::Plan plan;
  plan.dataset = "/data/tiny";
  plan.epsg = 32617;
  plan.aoi = {436000, 3350000, 436040, 3350020};
  plan.tile_size_m = 20;
  plan.overlap_m = 4;
  plan.h_min = -20;
  plan.h_max = 40;
  plan.rows = 1;
  plan.cols = 2;
  for (int c = 0; c < 2; ++c) {
    tiling::Tile t;
    t.id = "r0_c" + std::to_string(c);
    t.col = c;
    t.core = {436000.0 + 20 * c, 3350000, 436020.0 + 20 * c, 3350020};
    t.extent = {std::max(plan.aoi.e0, t.core.e0 - 2), 3350000, std::min(plan.aoi.e1, t.core.e1 + 2), 3350020};
    t.centre_e = 0.5 * (t.core.e0 + t.core.e1);
    t.centre_n = 0.5 * (t.core.n0 + t.core.n1);
    t.images = {{"img_00", 0.01, 0.03}, {"img_01", 0.02, 0.05}};
    if (c == 1) t.flags = {"only 1 image(s) see the whole tile"};
    plan.tiles.push_back(t);
  }
  const auto path = InputFile("", ".seed.json");
  tiling::WritePlan(path, plan);
  return {ReadBytes(path)};
}

}  // namespace satsplat::fuzz
