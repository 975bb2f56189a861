# The worker protocol (src/worker): messages, files, backends and the server loop in process; the process layer
# with /bin/sh; the client against the in-tree worker (`satsplat worker`) and against fake_worker, a worker that
# misbehaves on request (crash, garbage, wrong size, hang, exit at start, wrong protocol version).
add_executable(worker_fake_worker fake_worker.cc)
target_link_libraries(worker_fake_worker PRIVATE satsplat::worker)
satsplat_warnings(worker_fake_worker)

satsplat_add_test(worker worker SOURCES protocol_test.cc files_test.cc backends_test.cc server_test.cc
                  process_test.cc depth_maps_test.cc DEPS satsplat::worker)
satsplat_add_test(worker client SOURCES client_test.cc DEPS satsplat::worker)
target_compile_definitions(worker_client_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>"
                                                      FAKE_WORKER_EXE="$<TARGET_FILE:worker_fake_worker>")
add_dependencies(worker_client_test satsplat worker_fake_worker)

# The Python reference worker (workers/python) and the client against it: both need the worker environment that
# cluster/install-worker.sh creates (SATSPLAT_WORKER_VENV), and report SKIPPED where it is absent.
set(SATSPLAT_WORKER_VENV "${PROJECT_SOURCE_DIR}/.venv-worker" CACHE PATH
    "The Python worker's virtual environment (cluster/install-worker.sh)")
add_test(NAME worker/python COMMAND bash ${PROJECT_SOURCE_DIR}/workers/python/run_tests.sh ${SATSPLAT_WORKER_VENV})
set_tests_properties(worker/python PROPERTIES LABELS worker SKIP_RETURN_CODE 77 TIMEOUT 600
                     ENVIRONMENT "SATSPLAT_EXE=$<TARGET_FILE:satsplat>")
satsplat_add_test(worker python_worker SOURCES python_worker_test.cc DEPS satsplat::worker)
target_compile_definitions(worker_python_worker_test PRIVATE
                           SATSPLAT_WORKER_VENV="${SATSPLAT_WORKER_VENV}"
                           SATSPLAT_PYTHON_WORKER_DIR="${PROJECT_SOURCE_DIR}/workers/python")
