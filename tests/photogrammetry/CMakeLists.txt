satsplat_add_test(photogrammetry dsm_to_surfels
  SOURCES
    dsm_to_surfels_test.cc
  DEPS satsplat::photogrammetry)
