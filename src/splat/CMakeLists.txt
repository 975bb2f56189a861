# satsplat_splat: the affine and sun cameras, surfels, the differentiable 2DGS rasterizer (CPU backend), satellite
# image formation with sun shadows, and the rasterizer benchmark. Depends on Eigen and OpenMP only
# (docs/architecture.md, "Modules and layering").
satsplat_add_library(splat
  SOURCES camera.cc surfels.cc rasterizer.cc backend.cc sun_camera.cc shading.cc image_formation.cc bench.cc
  PUBLIC_DEPS Eigen3::Eigen OpenMP::OpenMP_CXX)

# The CUDA backend (rasterizer_cuda.h): the rasterizer's forward and backward on the device, with the per-pair
# math of pair_math.h instantiated by nvcc (pair_math_cuda.cu also keeps the header valid CUDA). Compile-only
# where there is no GPU; its tests skip there.
if(SATSPLAT_HAVE_CUDA)
  find_package(CUDAToolkit REQUIRED)
  satsplat_add_library(splat_cuda
    SOURCES rasterizer_cuda.cc rasterizer_cuda.cu pair_math_cuda.cu shading_cuda.cc shading_cuda.cu
    PUBLIC_DEPS satsplat::splat
    PRIVATE_DEPS CUDA::cudart)
  # C++17 is all pair_math.h needs; CMake 3.25 does not know nvcc's C++20 flag (CUDA20 dialect error). The
  # shared runtime, as CUDA::cudart links it (CMake would otherwise add the static one to the CUDA target too).
  set_target_properties(satsplat_splat_cuda PROPERTIES CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON
                                                       CUDA_RUNTIME_LIBRARY Shared)
  # No contraction of a * b + c into fused multiply-adds: the CPU kernels round every product and sum, and the
  # device follows them operation for operation (the alpha skip, the early stop and the median rank compare
  # float values, so rounding differences would move pixels across those thresholds).
  target_compile_options(satsplat_splat_cuda PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>)
endif()
