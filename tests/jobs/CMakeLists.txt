satsplat_add_test(jobs config SOURCES config_test.cc DEPS satsplat::jobs)
satsplat_add_test(jobs tile_job SOURCES tile_job_test.cc DEPS satsplat::jobs satsplat::synth satsplat::io GDAL::GDAL
                  nlohmann_json::nlohmann_json spdlog::spdlog LABELS e2e)
# The depth worker of the views stage: the fake worker of tests/worker (its depth is the input's first band).
target_compile_definitions(jobs_tile_job_test PRIVATE FAKE_WORKER_EXE="$<TARGET_FILE:worker_fake_worker>")
add_dependencies(jobs_tile_job_test worker_fake_worker)
satsplat_add_test(jobs checkpoint SOURCES checkpoint_test.cc DEPS satsplat::jobs)
satsplat_add_test(jobs runner SOURCES runner_test.cc DEPS satsplat::jobs nlohmann_json::nlohmann_json)
satsplat_add_test(jobs model_dsm SOURCES model_dsm_test.cc DEPS satsplat::jobs satsplat::io)
# The refine stage on tiny with the in-tree identity and classical workers (this build's satsplat).
satsplat_add_test(jobs refine_stage SOURCES refine_stage_test.cc DEPS satsplat::jobs satsplat::synth satsplat::io
                  nlohmann_json::nlohmann_json LABELS e2e)
target_compile_definitions(jobs_refine_stage_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>")
add_dependencies(jobs_refine_stage_test satsplat)
# The tile job on the CUDA backend against the CPU (skipped where there is no device).
if(SATSPLAT_HAVE_CUDA)
  satsplat_add_test(jobs tile_job_cuda SOURCES tile_job_cuda_test.cc DEPS satsplat::jobs satsplat::synth
                    satsplat::io satsplat::compute LABELS e2e cuda)
endif()
