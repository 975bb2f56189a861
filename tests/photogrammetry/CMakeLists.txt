satsplat_add_test(photogrammetry dsm_to_surfels
  SOURCES
    dsm_to_surfels_test.cc
  DEPS satsplat::photogrammetry)
satsplat_add_test(photogrammetry rectify
  SOURCES
    rectify_test.cc
  DEPS satsplat::photogrammetry satsplat::synth)
satsplat_add_test(photogrammetry triangulate
  SOURCES
    triangulate_test.cc
  DEPS satsplat::photogrammetry satsplat::synth)
satsplat_add_test(photogrammetry pairs
  SOURCES
    pairs_test.cc
  DEPS satsplat::photogrammetry satsplat::synth)
satsplat_add_test(photogrammetry tie_points
  SOURCES
    tie_points_test.cc
  DEPS satsplat::photogrammetry satsplat::synth satsplat::io spdlog::spdlog nlohmann_json::nlohmann_json)
satsplat_add_test(photogrammetry bias_adjustment
  SOURCES
    bias_adjustment_test.cc
  DEPS satsplat::photogrammetry satsplat::synth satsplat::io spdlog::spdlog nlohmann_json::nlohmann_json)
satsplat_add_test(photogrammetry matcher
  SOURCES
    matcher_test.cc
  DEPS satsplat::photogrammetry)
satsplat_add_test(photogrammetry fusion
  SOURCES
    fusion_test.cc
  DEPS satsplat::photogrammetry)
satsplat_add_test(photogrammetry stereo_dsm
  SOURCES
    stereo_dsm_test.cc
  DEPS satsplat::photogrammetry satsplat::synth)
satsplat_add_test(photogrammetry stereo
  SOURCES
    stereo_test.cc
  DEPS satsplat::photogrammetry satsplat::synth satsplat::io nlohmann_json::nlohmann_json)
satsplat_add_test(photogrammetry coverage
  SOURCES
    coverage_test.cc
  DEPS satsplat::photogrammetry satsplat::synth satsplat::io nlohmann_json::nlohmann_json)
