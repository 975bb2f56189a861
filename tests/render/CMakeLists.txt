satsplat_add_test(render render SOURCES novel_views_test.cc view_render_test.cc
                  DEPS satsplat::render satsplat::optim)
satsplat_add_test(render cli SOURCES render_cli_test.cc DEPS satsplat::render satsplat::synth nlohmann_json::nlohmann_json fmt::fmt)
target_include_directories(render_cli_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../cli)
target_compile_definitions(render_cli_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>")
add_dependencies(render_cli_test satsplat)
