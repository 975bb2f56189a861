find_package(GTest REQUIRED)
include(GoogleTest)

# Shared test main: seeds the test RNG per test from the test's name (reproducible, independent of order).
add_library(satsplat_test_main STATIC test_main.cc)
target_link_libraries(satsplat_test_main PUBLIC GTest::gtest GTest::gmock)
target_include_directories(satsplat_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
satsplat_warnings(satsplat_test_main)

set(SATSPLAT_TEST_DATA_DIR ${CMAKE_CURRENT_SOURCE_DIR}/data)

# satsplat_add_test(<module> <name> SOURCES ... DEPS ... [LABELS extra labels])
# Makes the binary <module>_<name>_test; ctest names are <module>/<Suite.Case>, labelled <module> + LABELS.
function(satsplat_add_test module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;LABELS" ${ARGN})
  set(target ${module}_${name}_test)
  add_executable(${target} ${ARG_SOURCES})
  target_link_libraries(${target} PRIVATE satsplat_test_main ${ARG_DEPS})
  target_compile_definitions(${target} PRIVATE SATSPLAT_TEST_DATA_DIR="${SATSPLAT_TEST_DATA_DIR}"
                                               SATSPLAT_BINARY_DIR="${PROJECT_BINARY_DIR}")
  satsplat_warnings(${target})
  # gtest_discover_tests writes PROPERTIES unquoted, so a list of labels would lose all but the first: set the
  # labels from a script that ctest includes after the discovered tests, on the list they leave behind.
  gtest_discover_tests(${target} TEST_PREFIX "${module}/" DISCOVERY_TIMEOUT 60 TEST_LIST ${target}_TESTS)
  set(labels ${module} ${ARG_LABELS})
  set(label_script ${CMAKE_CURRENT_BINARY_DIR}/${target}_labels.cmake)
  file(WRITE ${label_script}
       "if(${target}_TESTS)\n  set_tests_properties(\${${target}_TESTS} PROPERTIES LABELS \"${labels}\")\nendif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${label_script})
endfunction()

add_subdirectory(util)
add_subdirectory(geo)
add_subdirectory(io)
add_subdirectory(worker)
add_subdirectory(splat)
add_subdirectory(compute)
add_subdirectory(cli)
add_subdirectory(eval)
add_subdirectory(synth)
add_subdirectory(render)
add_subdirectory(report)
add_subdirectory(optim)
add_subdirectory(refine)
add_subdirectory(photogrammetry)
add_subdirectory(jobs)
add_subdirectory(fuzz)
# Suites of the distribution layer (tiling, mosaic, MPI runs, Slurm) land with their folders.
foreach(dir tiling mosaic mpi slurm)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
