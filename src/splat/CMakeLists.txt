# satsplat_splat: surfels, the differentiable 2DGS rasterizer (CPU backend), satellite image formation with sun
# shadows, and the rasterizer benchmark. Depends on Eigen and OpenMP only (ARCHITECTURE.md section 2).
satsplat_add_library(splat
  SOURCES surfels.cc rasterizer.cc sun_camera.cc image_formation.cc bench.cc
  PUBLIC_DEPS Eigen3::Eigen OpenMP::OpenMP_CXX)
