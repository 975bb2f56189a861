# Fuzz targets of the readers of untrusted input (tests/fuzz/fuzz_target.h, docs/reliability.md "Fuzzing").
# Normal build: each target linked with fuzz_driver.cc, run by ctest (label fuzz) as a short seeded pass over its
# seeds, its regression corpus (regressions/<target>/) and random mutations. -DSATSPLAT_FUZZ=ON with clang:
# linked against libFuzzer for coverage-guided runs (tests/fuzz/run_fuzzers.sh).
set(satsplat_fuzz_targets
    "rpc_gdal|satsplat::geo satsplat::io"
    "rpc_json|satsplat::io nlohmann_json::nlohmann_json"
    "satnerf_json|satsplat::io"
    "plan|satsplat::tiling"
    "job_toml|satsplat::jobs"
    "model_hdf5|satsplat::io")
# Mutations per target in the ctest pass.
set(SATSPLAT_FUZZ_CTEST_MUTATIONS 3000)

foreach(entry ${satsplat_fuzz_targets})
  string(REPLACE "|" ";" parts "${entry}")
  list(GET parts 0 name)
  list(GET parts 1 deps)
  separate_arguments(deps)
  set(target fuzz_${name})
  if(SATSPLAT_FUZZ)
    add_executable(${target} fuzz_${name}.cc fuzz_common.cc)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    # The same target with the driver: writes the seeds out as libFuzzer's starting corpus.
    add_executable(${target}_seeds fuzz_${name}.cc fuzz_common.cc fuzz_driver.cc)
    set(fuzz_binaries ${target} ${target}_seeds)
  else()
    add_executable(${target} fuzz_${name}.cc fuzz_common.cc fuzz_driver.cc)
    set(fuzz_binaries ${target})
    add_test(NAME fuzz/${name}.short_pass
             COMMAND ${target} --mutations ${SATSPLAT_FUZZ_CTEST_MUTATIONS} --seed 1
                     --corpus ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    set_tests_properties(fuzz/${name}.short_pass PROPERTIES LABELS fuzz TIMEOUT 300)
  endif()
  foreach(bin ${fuzz_binaries})
    target_link_libraries(${bin} PRIVATE ${deps})
    target_include_directories(${bin} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    target_compile_definitions(${bin} PRIVATE SATSPLAT_TEST_DATA_DIR="${SATSPLAT_TEST_DATA_DIR}")
    satsplat_warnings(${bin})
  endforeach()
  list(APPEND satsplat_fuzz_all ${fuzz_binaries})
endforeach()
add_custom_target(satsplat_fuzzers DEPENDS ${satsplat_fuzz_all})
