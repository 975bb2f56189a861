satsplat_add_test(splat surfels SOURCES surfels_test.cc DEPS satsplat::splat)
satsplat_add_test(splat camera SOURCES camera_test.cc DEPS satsplat::splat)
satsplat_add_test(splat sun_camera SOURCES sun_camera_test.cc DEPS satsplat::splat)
satsplat_add_test(splat rasterizer SOURCES rasterizer_test.cc DEPS satsplat::splat)
satsplat_add_test(splat backend SOURCES backend_test.cc DEPS satsplat::splat)
satsplat_add_test(splat rasterizer_grad SOURCES rasterizer_grad_test.cc DEPS satsplat::splat LABELS gradcheck)
satsplat_add_test(splat shading SOURCES shading_test.cc DEPS satsplat::splat)
satsplat_add_test(splat image_formation SOURCES image_formation_test.cc DEPS satsplat::splat)
satsplat_add_test(splat image_formation_grad SOURCES image_formation_grad_test.cc DEPS satsplat::splat
                  LABELS gradcheck)
# The image formation's sequence over an executor (image_formation_kernels.h) on the host, against the CPU's.
satsplat_add_test(splat image_formation_kernels SOURCES image_formation_kernels_test.cc DEPS satsplat::splat)

# The CUDA rasterizer against the CPU one (skipped where there is no device).
if(SATSPLAT_HAVE_CUDA)
  satsplat_add_test(splat rasterizer_cuda SOURCES rasterizer_cuda_test.cc DEPS satsplat::splat_cuda LABELS cuda)
  satsplat_add_test(splat shading_cuda SOURCES shading_cuda_test.cc DEPS satsplat::splat_cuda LABELS cuda)
  satsplat_add_test(splat image_formation_cuda SOURCES image_formation_cuda_test.cc DEPS satsplat::splat_cuda
                    LABELS cuda)
endif()

# Google Benchmark binary (not registered with ctest): the rasterizer on the seeded city workloads.
if(SATSPLAT_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(splat_raster_benchmark raster_benchmark.cc)
  target_link_libraries(splat_raster_benchmark PRIVATE satsplat::splat benchmark::benchmark)
  satsplat_warnings(splat_raster_benchmark)
endif()
