# satsplat_compute: where the renders run (docs/architecture.md, "Compute backends"): compute.backend
# (auto|cpu|cuda) resolved to a splat::RasterBackend, with the parity probe that a device backend passes before a
# run uses it, and the training step made resident on a device backend (resident.h). Links the CUDA backend where the build has one.
satsplat_add_library(compute
  SOURCES backend_choice.cc parity_probe.cc resident.cc
  PUBLIC_DEPS satsplat::splat satsplat::optim
  PRIVATE_DEPS satsplat::util)
if(SATSPLAT_HAVE_CUDA)
  target_link_libraries(satsplat_compute PRIVATE satsplat::splat_cuda satsplat::optim_cuda)
  target_compile_definitions(satsplat_compute PRIVATE SATSPLAT_WITH_CUDA_BACKEND)
endif()
