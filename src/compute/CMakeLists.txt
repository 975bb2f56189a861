# satsplat_compute: where the renders run (docs/architecture.md, "Compute backends"): compute.backend
# (auto|cpu|cuda) resolved to a splat::RasterBackend, with the parity probe that a device backend passes before a
# run uses it. Links the CUDA backend where the build has one.
satsplat_add_library(compute
  SOURCES backend_choice.cc parity_probe.cc
  PUBLIC_DEPS satsplat::splat
  PRIVATE_DEPS satsplat::util)
if(SATSPLAT_HAVE_CUDA)
  target_link_libraries(satsplat_compute PRIVATE satsplat::splat_cuda)
  target_compile_definitions(satsplat_compute PRIVATE SATSPLAT_WITH_CUDA_BACKEND)
endif()
