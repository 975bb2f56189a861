# The CUDA backend's check as a project of its own, for a GPU machine that has CUDA, CMake, ninja and a C++ compiler but
# none of satsplat's other dependencies and no package registry (the lent device machines). Eigen and GoogleTest come as
# source folders (EIGEN_DIR, GTEST_DIR; `bash cluster/gpu_check.sh --prepare` copies Debian's into .gpu-deps/, with
# fmt's headers: FMT_DIR). Builds src/splat on both backends, the parity probe of src/compute, src/optim (the trainer,
# and the Adam step, the losses' per-pixel work and densification's selection on both; of src/geo only what the trainer
# needs, without PROJ and ERFA), the CUDA parity tests of tests/splat and tests/optim (the trainer's included) and
# gpu_bench (the probe and `bench raster` on both backends). The tile job's (tests/jobs/tile_job_cuda_test.cc: GDAL,
# HDF5, ...) builds with the project only.
cmake_minimum_required(VERSION 3.22)
project(satsplat_gpu_check LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CUDA_STANDARD 17)
set(CMAKE_CUDA_STANDARD_REQUIRED ON)
# Before CUDA is enabled, which would otherwise pick nvcc's default (sm_75, without the warp reductions used).
if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
  set(CMAKE_CUDA_ARCHITECTURES "80;90")
endif()
enable_language(CUDA)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(EIGEN_DIR "" CACHE PATH "Eigen's include folder (holding Eigen/Core)")
set(GTEST_DIR "" CACHE PATH "GoogleTest's source folder (holding googletest/ and googlemock/)")
set(FMT_DIR "" CACHE PATH "the folder holding fmt/format.h")
if(NOT EXISTS "${EIGEN_DIR}/Eigen/Core" OR NOT EXISTS "${GTEST_DIR}/CMakeLists.txt" OR
   NOT EXISTS "${FMT_DIR}/fmt/format.h")
  message(FATAL_ERROR
          "gpu_check needs -DEIGEN_DIR=... -DGTEST_DIR=... -DFMT_DIR=... (bash cluster/gpu_check.sh --prepare)")
endif()

get_filename_component(ROOT "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
find_package(OpenMP REQUIRED)
find_package(CUDAToolkit REQUIRED)
set(INSTALL_GTEST OFF CACHE BOOL "" FORCE)
add_subdirectory("${GTEST_DIR}" googletest EXCLUDE_FROM_ALL)

add_library(check_splat STATIC
  ${ROOT}/src/splat/camera.cc ${ROOT}/src/splat/surfels.cc ${ROOT}/src/splat/rasterizer.cc
  ${ROOT}/src/splat/backend.cc ${ROOT}/src/splat/sun_camera.cc ${ROOT}/src/splat/shading.cc
  ${ROOT}/src/splat/image_formation.cc ${ROOT}/src/splat/bench.cc
  ${ROOT}/src/splat/rasterizer_cuda.cc ${ROOT}/src/splat/rasterizer_cuda.cu ${ROOT}/src/splat/pair_math_cuda.cu
  ${ROOT}/src/splat/shading_cuda.cc ${ROOT}/src/splat/shading_cuda.cu
  ${ROOT}/src/splat/raster_executor_cuda.cc ${ROOT}/src/splat/raster_executor_cuda.cu
  ${ROOT}/src/splat/image_formation_cuda.cc
  ${ROOT}/src/optim/adam.cc ${ROOT}/src/optim/adam_cuda.cu
  ${ROOT}/src/optim/losses_cuda.cc ${ROOT}/src/optim/losses_cuda.cu
  ${ROOT}/src/optim/densify_cuda.cc ${ROOT}/src/optim/densify_cuda.cu
  ${ROOT}/src/optim/resident_step_cuda.cc ${ROOT}/src/optim/resident_step_cuda.cu
  ${ROOT}/src/optim/losses.cc ${ROOT}/src/optim/densify.cc ${ROOT}/src/optim/geometry_terms.cc
  ${ROOT}/src/optim/model.cc ${ROOT}/src/optim/multiscale.cc ${ROOT}/src/optim/options.cc
  ${ROOT}/src/optim/trainer.cc
  ${ROOT}/src/geo/sun_camera.cc ${ROOT}/src/geo/novel_camera.cc ${ROOT}/src/util/rng.cc
  ${ROOT}/src/compute/parity_probe.cc)
target_include_directories(check_splat PUBLIC ${ROOT}/src ${ROOT} ${EIGEN_DIR} ${FMT_DIR})
# fmt header-only (the trainer's messages), as the lent machines have no libfmt.
target_compile_definitions(check_splat PUBLIC FMT_HEADER_ONLY)
target_link_libraries(check_splat PUBLIC OpenMP::OpenMP_CXX CUDA::cudart)
set_target_properties(check_splat PROPERTIES CUDA_RUNTIME_LIBRARY Shared)
# As the project's build (src/splat/CMakeLists.txt): no fused multiply-adds on the device.
target_compile_options(check_splat PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>)

# The parity suites (tests/<module>/<suite>_test.cc), each its own binary.
foreach(path splat/rasterizer_cuda splat/shading_cuda splat/image_formation_cuda splat/image_formation_kernels
             optim/adam_cuda optim/losses_cuda optim/loss_kernels
             optim/densify_cuda optim/densify_kernels optim/trainer_cuda optim/resident_step
             optim/resident_step_cuda)
  get_filename_component(suite ${path} NAME)
  add_executable(${suite}_test ${ROOT}/tests/${path}_test.cc ${ROOT}/tests/test_main.cc)
  target_include_directories(${suite}_test PRIVATE ${ROOT}/tests ${ROOT}/tests/splat ${ROOT}/tests/optim)
  target_compile_definitions(${suite}_test PRIVATE SATSPLAT_TEST_DATA_DIR="${ROOT}/tests/data"
                                                   SATSPLAT_BINARY_DIR="${PROJECT_BINARY_DIR}")
  target_link_libraries(${suite}_test PRIVATE check_splat gtest gmock)
endforeach()

add_executable(gpu_bench gpu_bench.cc)
target_link_libraries(gpu_bench PRIVATE check_splat)
