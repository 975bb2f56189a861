# DSM metrics against LiDAR ground truth (paper eq. maereg_fixed) and the `satsplat eval dsm` report.
satsplat_add_library(eval
  SOURCES dsm_metrics.cc dsm_eval.cc image_eval.cc image_metrics.cc lpips.cc
  PUBLIC_DEPS satsplat::io satsplat::util nlohmann_json::nlohmann_json Eigen3::Eigen
  PRIVATE_DEPS GDAL::GDAL OpenMP::OpenMP_CXX spdlog::spdlog)
