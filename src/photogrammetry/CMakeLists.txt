# satsplat_photogrammetry: the photogrammetric initialisation: DSM -> surfels, and the stereo steps (tie points,
# RPC bias adjustment, pair selection, rectification, matching, triangulation, fusion) (docs/architecture.md,
# "Modules and layering"). One source per line so that parallel additions do not conflict.
satsplat_add_library(photogrammetry
  SOURCES
    bias_adjustment.cc
    coverage.cc
    dsm_to_surfels.cc
    fusion.cc
    matcher.cc
    pairs.cc
    rectify.cc
    stereo.cc
    stereo_area.cc
    tie_points.cc
    triangulate.cc
  PUBLIC_DEPS satsplat::io satsplat::geo satsplat::splat satsplat::util
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_features2d opencv_calib3d Ceres::ceres spdlog::spdlog
               nlohmann_json::nlohmann_json)
