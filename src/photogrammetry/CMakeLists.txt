# satsplat_photogrammetry: the photogrammetric initialisation, DSM -> surfels (docs/architecture.md, "Modules and
# layering").
satsplat_add_library(photogrammetry
  SOURCES
    dsm_to_surfels.cc
    fusion.cc
    matcher.cc
    pairs.cc
    rectify.cc
    triangulate.cc
  PUBLIC_DEPS satsplat::io satsplat::geo satsplat::splat satsplat::util)
target_link_libraries(satsplat_photogrammetry PRIVATE ${OpenCV_LIBS})
