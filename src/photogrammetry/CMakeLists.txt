#satsplat_photogrammetry : the photogrammetric initialisation, DSM->surfels(docs / architecture.md, "Modules and
#layering ").
satsplat_add_library(photogrammetry SOURCES dsm_to_surfels.cc tie_points.cc bias_adjustment.cc PUBLIC_DEPS
                         satsplat::io satsplat::geo satsplat::splat satsplat::util PRIVATE_DEPS opencv_core
                             opencv_features2d Ceres::ceres spdlog::spdlog nlohmann_json::nlohmann_json)
