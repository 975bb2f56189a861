satsplat_add_test(tiling plan SOURCES plan_test.cc DEPS satsplat::tiling satsplat::synth satsplat::io
                  nlohmann_json::nlohmann_json)
