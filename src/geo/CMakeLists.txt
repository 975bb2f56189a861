satsplat_add_library(geo
  SOURCES affine.cc frame.cc rpc.cc sun.cc
  PUBLIC_DEPS satsplat::splat satsplat::util Eigen3::Eigen
  PRIVATE_DEPS PROJ::proj PkgConfig::ERFA)
