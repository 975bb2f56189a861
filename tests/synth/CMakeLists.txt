satsplat_add_test(synth synth SOURCES heightfield_test.cc synth_test.cc
                  DEPS satsplat::synth satsplat::io nlohmann_json::nlohmann_json)
