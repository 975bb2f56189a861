# tiling: the AOI cut into overlapping tiles, the images of each tile, the plan file
# (docs/architecture.md, "Distribution: plan, run, mosaic (tiling, cluster, mosaic)").
satsplat_add_library(tiling
  SOURCES plan.cc
  PUBLIC_DEPS satsplat::io satsplat::geo satsplat::util
  PRIVATE_DEPS satsplat::photogrammetry nlohmann_json::nlohmann_json spdlog::spdlog)
