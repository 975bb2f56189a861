satsplat_add_library(synth
  SOURCES camera.cc heightfield.cc init_dsm.cc oracle_backend.cc render.cc scene.cc synth.cc truth_view.cc
  PUBLIC_DEPS satsplat::io satsplat::geo satsplat::util satsplat::worker
  PRIVATE_DEPS OpenMP::OpenMP_CXX spdlog::spdlog nlohmann_json::nlohmann_json)
