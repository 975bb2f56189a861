satsplat_add_test(synth synth SOURCES heightfield_test.cc synth_test.cc
                  DEPS satsplat::synth satsplat::io nlohmann_json::nlohmann_json)
satsplat_add_test(synth truth_view SOURCES truth_view_test.cc
                  DEPS satsplat::synth satsplat::eval satsplat::io nlohmann_json::nlohmann_json)
satsplat_add_test(synth oracle_backend SOURCES oracle_backend_test.cc
                  DEPS satsplat::synth satsplat::worker nlohmann_json::nlohmann_json)
