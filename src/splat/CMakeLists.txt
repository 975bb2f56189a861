# satsplat_splat: the affine and sun cameras, surfels, the differentiable 2DGS rasterizer (CPU backend), satellite
# image formation with sun shadows, and the rasterizer benchmark. Depends on Eigen and OpenMP only
# (docs/architecture.md, "Modules and layering").
satsplat_add_library(splat
  SOURCES camera.cc surfels.cc rasterizer.cc backend.cc sun_camera.cc shading.cc image_formation.cc bench.cc
  PUBLIC_DEPS Eigen3::Eigen OpenMP::OpenMP_CXX)

# The CUDA backend (rasterizer_cuda.h): the rasterizer's forward and backward on the device, with the per-pair
# math of pair_math.h instantiated by nvcc (pair_math_cuda.cu also keeps the header valid CUDA), the shading
# (shading_cuda.h) and the whole image formation on device buffers (image_formation_cuda.h). Compile-only
# where there is no GPU; its tests skip there.
if(SATSPLAT_HAVE_CUDA)
  satsplat_add_cuda_library(splat_cuda
    SOURCES rasterizer_cuda.cc rasterizer_cuda.cu pair_math_cuda.cu shading_cuda.cc shading_cuda.cu
            raster_executor_cuda.cc raster_executor_cuda.cu image_formation_cuda.cc
    PUBLIC_DEPS satsplat::splat)
endif()
