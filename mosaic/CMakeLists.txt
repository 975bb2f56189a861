# mosaic: bisector mosaics of tile DSMs and Gaussians, COG output
# (docs/architecture.md, "Distribution: plan, run, mosaic (tiling, cluster, mosaic)").
satsplat_add_library(mosaic
  SOURCES mosaic.cc
  PUBLIC_DEPS satsplat::io satsplat::splat satsplat::util Eigen3::Eigen
  PRIVATE_DEPS spdlog::spdlog)
