satsplat_add_library(jobs
  SOURCES
    checkpoint.cc
    config.cc
    job_context.cc
    model_dsm.cc
    runner.cc
    stages/export.cc
    stages/initialise.cc
    stages/optimise.cc
    stages/refine.cc
    stages/registry.cc
    stages/stereo.cc
    stages/views.cc
    step_profile.cc
    tile_depth.cc
    tile_job.cc
  PUBLIC_DEPS satsplat::optim satsplat::refine satsplat::worker satsplat::io satsplat::geo satsplat::util
  PRIVATE_DEPS satsplat::compute satsplat::photogrammetry satsplat::eval satsplat::render satsplat::report satsplat::splat spdlog::spdlog
               tomlplusplus::tomlplusplus
               OpenMP::OpenMP_CXX nlohmann_json::nlohmann_json)
