# MPI (OpenMPI 4.1 from Debian): the coordinator and workers of `satsplat run`.
find_package(MPI REQUIRED COMPONENTS CXX)

# The coordinator, the rank -> GPU binding and the run folder's mosaic
# (docs/architecture.md, "Distribution: plan, run, mosaic (tiling, cluster, mosaic)").
add_library(satsplat_cluster STATIC run/run.cc run/gpu_binding.cc)
add_library(satsplat::cluster ALIAS satsplat_cluster)
target_include_directories(satsplat_cluster PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(satsplat_cluster PUBLIC MPI::MPI_CXX satsplat::jobs satsplat::tiling satsplat::mosaic
                                       satsplat::util PRIVATE nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt)
if(SATSPLAT_HAVE_CUDA)
  find_package(CUDAToolkit)
  if(TARGET CUDA::cudart)
    target_link_libraries(satsplat_cluster PRIVATE CUDA::cudart)
    target_compile_definitions(satsplat_cluster PRIVATE SATSPLAT_WITH_CUDA_RUNTIME)
  endif()
endif()
satsplat_warnings(satsplat_cluster)

# The executable: one source per command (cluster/commands/<name>.cc).
add_executable(satsplat
  main.cc
  commands/bench.cc
  commands/dataset.cc
  commands/depth.cc
  commands/eval.cc
  commands/plan.cc
  commands/reconstruct.cc
  commands/render.cc
  commands/report.cc
  commands/run.cc
  commands/stereo.cc
  commands/synth.cc
  commands/worker.cc)
target_include_directories(satsplat PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(satsplat PRIVATE satsplat::io satsplat::geo satsplat::util CLI11::CLI11 spdlog::spdlog
                                       nlohmann_json::nlohmann_json satsplat::cluster satsplat::tiling
                                       satsplat::splat satsplat::eval satsplat::synth satsplat::jobs
                                       satsplat::photogrammetry satsplat::worker satsplat::render
                                       satsplat::report satsplat::compute)
satsplat_warnings(satsplat)
install(TARGETS satsplat RUNTIME DESTINATION bin)
