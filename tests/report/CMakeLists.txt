satsplat_add_test(report report SOURCES report_test.cc
                  DEPS satsplat::report satsplat::io nlohmann_json::nlohmann_json fmt::fmt)
# The page in a real headless browser (Debian's chromium, cluster/install-deps.sh); skipped where it is missing.
satsplat_add_test(report browser SOURCES browser_test.cc
                  DEPS satsplat::report satsplat::io nlohmann_json::nlohmann_json fmt::fmt LABELS browser)
satsplat_add_test(report cli SOURCES report_cli_test.cc
                  DEPS satsplat::report satsplat::io nlohmann_json::nlohmann_json fmt::fmt)
target_include_directories(report_cli_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../cli)
target_compile_definitions(report_cli_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>")
add_dependencies(report_cli_test satsplat)
