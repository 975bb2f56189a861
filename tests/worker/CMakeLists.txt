# The worker protocol (src/worker): messages, files, backends and the server loop in process; the process layer
# with /bin/sh; the client against the in-tree worker (`satsplat worker`) and against fake_worker, a worker that
# misbehaves on request (crash, garbage, wrong size, hang, exit at start, wrong protocol version).
add_executable(worker_fake_worker fake_worker.cc)
target_link_libraries(worker_fake_worker PRIVATE satsplat::worker)
satsplat_warnings(worker_fake_worker)

satsplat_add_test(worker worker SOURCES protocol_test.cc files_test.cc backends_test.cc server_test.cc
                  process_test.cc DEPS satsplat::worker)
satsplat_add_test(worker client SOURCES client_test.cc DEPS satsplat::worker)
target_compile_definitions(worker_client_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>"
                                                      FAKE_WORKER_EXE="$<TARGET_FILE:worker_fake_worker>")
add_dependencies(worker_client_test satsplat worker_fake_worker)
