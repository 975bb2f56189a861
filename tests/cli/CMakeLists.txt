satsplat_add_test(cli cli SOURCES cli_test.cc DEPS satsplat::util satsplat::io nlohmann_json::nlohmann_json)
target_compile_definitions(cli_cli_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>")
add_dependencies(cli_cli_test satsplat)
satsplat_add_test(cli synth_cli SOURCES synth_cli_test.cc DEPS satsplat::util nlohmann_json::nlohmann_json
                  LABELS slow)
target_compile_definitions(cli_synth_cli_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>")
add_dependencies(cli_synth_cli_test satsplat)
satsplat_add_test(cli reconstruct_cli SOURCES reconstruct_cli_test.cc DEPS satsplat::util satsplat::io nlohmann_json::nlohmann_json
                  LABELS e2e)
target_compile_definitions(cli_reconstruct_cli_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>")
add_dependencies(cli_reconstruct_cli_test satsplat)
satsplat_add_test(cli stereo_cli SOURCES stereo_cli_test.cc DEPS satsplat::util nlohmann_json::nlohmann_json fmt::fmt
                  LABELS e2e)
target_compile_definitions(cli_stereo_cli_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>")
add_dependencies(cli_stereo_cli_test satsplat)

satsplat_add_test(cli depth_cli SOURCES depth_cli_test.cc DEPS satsplat::io satsplat::util)
target_compile_definitions(cli_depth_cli_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>"
                                                      FAKE_WORKER_EXE="$<TARGET_FILE:worker_fake_worker>")
add_dependencies(cli_depth_cli_test satsplat worker_fake_worker)
