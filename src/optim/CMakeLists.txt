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
