# satsplat_splat: the affine and sun cameras, surfels, the differentiable 2DGS rasterizer (CPU backend), satellite
# image formation with sun shadows, and the rasterizer benchmark. Depends on Eigen and OpenMP only
# (docs/architecture.md, "Modules and layering").
satsplat_add_library(splat
  SOURCES camera.cc surfels.cc rasterizer.cc sun_camera.cc image_formation.cc bench.cc
  PUBLIC_DEPS Eigen3::Eigen OpenMP::OpenMP_CXX)

# The per-pair math (pair_math.h) instantiated by nvcc, compile-only where there is no GPU: it keeps the header
# valid CUDA so that a CUDA backend computes the same function as the CPU one.
if(SATSPLAT_HAVE_CUDA)
  add_library(satsplat_splat_cuda STATIC pair_math_cuda.cu)
  add_library(satsplat::splat_cuda ALIAS satsplat_splat_cuda)
  target_include_directories(satsplat_splat_cuda PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>)
  # C++17 is all pair_math.h needs; CMake 3.25 does not know nvcc's C++20 flag (CUDA20 dialect error).
  set_target_properties(satsplat_splat_cuda PROPERTIES CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON
                                                       POSITION_INDEPENDENT_CODE ON)
endif()
