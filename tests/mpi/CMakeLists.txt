# MPI runs of `satsplat run` through mpiexec (as root in CI: --allow-run-as-root --oversubscribe).
find_package(MPI REQUIRED COMPONENTS CXX)
satsplat_add_test(mpi run SOURCES mpi_run_test.cc DEPS satsplat::jobs satsplat::tiling satsplat::synth satsplat::io
                  nlohmann_json::nlohmann_json LABELS e2e)
target_compile_definitions(mpi_run_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>"
                                                SATSPLAT_MPIEXEC="${MPIEXEC_EXECUTABLE}")
add_dependencies(mpi_run_test satsplat)
satsplat_add_test(mpi gpu_binding SOURCES gpu_binding_test.cc DEPS satsplat::cluster)
