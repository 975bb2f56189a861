satsplat_add_library(geo
  SOURCES affine.cc novel_camera.cc frame.cc rpc.cc sun.cc sun_camera.cc
  PUBLIC_DEPS satsplat::splat satsplat::util Eigen3::Eigen
  PRIVATE_DEPS PROJ::proj PkgConfig::ERFA)
