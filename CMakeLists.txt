cmake_minimum_required(VERSION 3.25)
project(satsplat VERSION 0.1.0 DESCRIPTION "Satellite 2D Gaussian splatting with shadows and a diffusion prior"
        LANGUAGES C CXX)

# ---------------------------------------------------------------------------------------------------------------
# Options
# ---------------------------------------------------------------------------------------------------------------
set(SATSPLAT_CUDA "AUTO" CACHE STRING "Build the CUDA backend: AUTO (when nvcc is found), ON or OFF")
set_property(CACHE SATSPLAT_CUDA PROPERTY STRINGS AUTO ON OFF)
option(SATSPLAT_BUILD_TESTS "Build the GoogleTest suites" ON)
option(SATSPLAT_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
option(SATSPLAT_WERROR "Treat warnings in satsplat's own code as errors" ON)
option(SATSPLAT_FUZZ "Build the fuzz targets against libFuzzer, everything with ASan + UBSan (clang only; tests/fuzz/run_fuzzers.sh)" OFF)

option(SATSPLAT_CCACHE "Compile through ccache when it is installed" ON)

# ccache, with the source folder as its base: a second clone of the repository (a CI checkout) hits the
# cache that another clone filled, as the compiler's paths are rewritten relative to the source folder.
if(SATSPLAT_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(SATSPLAT_CCACHE_PROGRAM ccache)
  if(SATSPLAT_CCACHE_PROGRAM)
    set(satsplat_launcher ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR} CCACHE_NOHASHDIR=1
                          ${SATSPLAT_CCACHE_PROGRAM})
    set(CMAKE_C_COMPILER_LAUNCHER ${satsplat_launcher})
    set(CMAKE_CXX_COMPILER_LAUNCHER ${satsplat_launcher})
    message(STATUS "satsplat: compiling through ${SATSPLAT_CCACHE_PROGRAM} (SATSPLAT_CCACHE=OFF to stop)")
  endif()
endif()

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# CUDA: compile-only where there is no GPU; the same per-pair math is instantiated by nvcc.
set(SATSPLAT_HAVE_CUDA OFF)
if(NOT SATSPLAT_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
    # CUDA 13 dropped architectures below sm_75; Ampere and Hopper are what the clusters run. A T4 (sm_75) needs
    # -DCMAKE_CUDA_ARCHITECTURES=75;80;90; without its code the parity probe refuses the device (auto: the CPU).
    set(CMAKE_CUDA_ARCHITECTURES "80;90")
  endif()
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    enable_language(CUDA)
    set(CMAKE_CUDA_STANDARD 17)  # CMake 3.25 knows no CUDA 20 dialect for nvcc 13
    set(CMAKE_CUDA_STANDARD_REQUIRED ON)
    set(SATSPLAT_HAVE_CUDA ON)
  elseif(SATSPLAT_CUDA STREQUAL "ON")
    message(FATAL_ERROR "SATSPLAT_CUDA=ON but no CUDA compiler (nvcc) was found")
  endif()
endif()
message(STATUS "satsplat: CUDA backend ${SATSPLAT_HAVE_CUDA}")

# ---------------------------------------------------------------------------------------------------------------
# Dependencies (Debian 12 packages, installed by cluster/install-deps.sh)
# ---------------------------------------------------------------------------------------------------------------
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED COMPONENTS CXX)
find_package(fmt REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json 3.11 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(GDAL REQUIRED)
find_package(PROJ REQUIRED CONFIG)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ERFA REQUIRED IMPORTED_TARGET erfa)
find_package(tomlplusplus REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc features2d calib3d photo)
find_package(Ceres REQUIRED)

# ---------------------------------------------------------------------------------------------------------------
# Helpers: one CMake target per module (satsplat_<name>), tests labelled by module.
# ---------------------------------------------------------------------------------------------------------------
function(satsplat_warnings target)
  target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow
                                           -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion>)
  if(SATSPLAT_WERROR)
    target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-Werror>)
  endif()
endfunction()

# satsplat_add_library(<name> SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...])
function(satsplat_add_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(satsplat_${name} ${ARG_SOURCES})
  add_library(satsplat::${name} ALIAS satsplat_${name})
  target_include_directories(satsplat_${name} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src>
                                                     $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
  target_link_libraries(satsplat_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  set_target_properties(satsplat_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  satsplat_warnings(satsplat_${name})
endfunction()

# satsplat_add_cuda_library(<name> SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...]): a library with CUDA
# translation units (SATSPLAT_HAVE_CUDA only), linked to the CUDA runtime. C++17 for nvcc (CMake 3.25 does not know
# nvcc's C++20 flag: CUDA20 dialect error); the shared runtime, as CUDA::cudart links it (CMake would otherwise add
# the static one to the CUDA target too); no contraction of a * b + c into fused multiply-adds: the CPU code rounds
# every product and sum, and the device follows it operation for operation (the rasterizer's alpha skip, early
# stop and median rank compare float values; the parity tests compare the shading and Adam to the bit).
function(satsplat_add_cuda_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  find_package(CUDAToolkit REQUIRED)
  satsplat_add_library(${name} SOURCES ${ARG_SOURCES} PUBLIC_DEPS ${ARG_PUBLIC_DEPS}
                       PRIVATE_DEPS CUDA::cudart ${ARG_PRIVATE_DEPS})
  set_target_properties(satsplat_${name} PROPERTIES CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON
                                                    CUDA_RUNTIME_LIBRARY Shared)
  target_compile_options(satsplat_${name} PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>)
endfunction()

# Fuzzing (tests/fuzz): every library instrumented for libFuzzer's coverage and the sanitizers.
if(SATSPLAT_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "SATSPLAT_FUZZ=ON needs clang (-DCMAKE_CXX_COMPILER=clang++): libFuzzer is clang's")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

add_subdirectory(src)
add_subdirectory(jobs)
add_subdirectory(tiling)
add_subdirectory(mosaic)
add_subdirectory(cluster)

if(SATSPLAT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
