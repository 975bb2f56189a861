satsplat_add_test(optim losses SOURCES losses_test.cc DEPS satsplat::optim LABELS gradcheck)
satsplat_add_test(optim loss_kernels SOURCES loss_kernels_test.cc DEPS satsplat::optim)
satsplat_add_test(optim densify_kernels SOURCES densify_kernels_test.cc DEPS satsplat::optim)
satsplat_add_test(optim trainer SOURCES trainer_test.cc DEPS satsplat::optim)
satsplat_add_test(optim adam SOURCES adam_test.cc DEPS satsplat::optim)
satsplat_add_test(optim densify SOURCES densify_test.cc DEPS satsplat::optim)
satsplat_add_test(optim multiscale SOURCES multiscale_test.cc DEPS satsplat::optim)
satsplat_add_test(optim trainer_state SOURCES trainer_state_test.cc DEPS satsplat::optim)
satsplat_add_test(optim geometry_grad SOURCES geometry_grad_test.cc DEPS satsplat::optim LABELS gradcheck)
# The resident step (resident_step.h) on the host executor against Trainer::Step.
satsplat_add_test(optim resident_step SOURCES resident_step_test.cc DEPS satsplat::optim)

# The trainer, the Adam step, the losses and densification on the CUDA device against the CPU (skipped where there is no device).
if(SATSPLAT_HAVE_CUDA)
  satsplat_add_test(optim trainer_cuda SOURCES trainer_cuda_test.cc DEPS satsplat::optim satsplat::splat_cuda
                    LABELS cuda)
  satsplat_add_test(optim adam_cuda SOURCES adam_cuda_test.cc DEPS satsplat::optim satsplat::optim_cuda
                    satsplat::splat_cuda LABELS cuda)
  satsplat_add_test(optim losses_cuda SOURCES losses_cuda_test.cc DEPS satsplat::optim satsplat::optim_cuda
                    satsplat::splat_cuda LABELS cuda)
  satsplat_add_test(optim densify_cuda SOURCES densify_cuda_test.cc DEPS satsplat::optim satsplat::optim_cuda
                    satsplat::splat_cuda LABELS cuda)
  satsplat_add_test(optim resident_step_cuda SOURCES resident_step_cuda_test.cc DEPS satsplat::optim
                    satsplat::optim_cuda satsplat::splat_cuda LABELS cuda)
endif()
