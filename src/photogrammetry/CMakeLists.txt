# satsplat_photogrammetry: the photogrammetric initialisation (ARCHITECTURE.md section 5): DSM -> surfels.
satsplat_add_library(photogrammetry
  SOURCES
    dsm_to_surfels.cc
  PUBLIC_DEPS satsplat::io satsplat::geo satsplat::splat satsplat::util)
