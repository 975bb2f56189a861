# satsplat_optim: the geometric optimisation (losses with gradients; training loop). Depends on splat, geo and util
# (docs/architecture.md, "Modules and layering"). One source per line so that parallel additions do not conflict.
satsplat_add_library(optim
  SOURCES
    losses.cc
    adam.cc
    densify.cc
    geometry_terms.cc
    model.cc
    multiscale.cc
    options.cc
    trainer.cc
  PUBLIC_DEPS satsplat::splat satsplat::geo satsplat::util
  PRIVATE_DEPS OpenMP::OpenMP_CXX)

# The Adam step (adam_cuda.h: adam_math.h's element step, the CPU's to the bit), the losses' per-pixel work
# (losses_cuda.h: loss_math.h's maths), densification's selection (densify_cuda.h) and the whole resident training
# step (resident_step_cuda.h) on a CUDA device. Compile-only where there is no GPU; their tests skip there.
if(SATSPLAT_HAVE_CUDA)
  satsplat_add_cuda_library(optim_cuda SOURCES adam_cuda.cu losses_cuda.cc losses_cuda.cu densify_cuda.cc densify_cuda.cu
                            resident_step_cuda.cc resident_step_cuda.cu
                            PUBLIC_DEPS satsplat::optim satsplat::splat PRIVATE_DEPS satsplat::splat_cuda satsplat::util)
endif()
