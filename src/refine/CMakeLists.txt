# satsplat_refine: shadow-guided generative refinement (paper): the pseudo-view sampler and the pieces of a
# refinement cycle (docs/architecture.md, "The refine stage"). Depends on optim, geo, splat, io, worker, util.
# One source per line so that parallel additions do not conflict.
satsplat_add_library(refine
  SOURCES
    refine.cc
    sampler.cc
  PUBLIC_DEPS satsplat::optim satsplat::geo satsplat::splat satsplat::io satsplat::worker satsplat::util)
