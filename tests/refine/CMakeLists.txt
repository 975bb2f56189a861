# The refine module (src/refine): the pseudo-view sampler and the pieces of a refinement cycle. The refine stage
# of the tile job is tested in tests/jobs (refine_stage_test.cc).
satsplat_add_test(refine refine SOURCES sampler_test.cc refine_test.cc DEPS satsplat::refine)
