# satsplat_worker: the model-worker protocol (docs/formats.md, "The worker protocol"): the client that starts
# a worker process and talks to it (process, protocol, client), and the in-tree worker's loop and backends
# (server, backends) behind `satsplat worker`. One source per line so that parallel additions do not conflict.
satsplat_add_library(worker
  SOURCES
    backends.cc
    client.cc
    depth_maps.cc
    files.cc
    process.cc
    protocol.cc
    server.cc
  PUBLIC_DEPS satsplat::io satsplat::util nlohmann_json::nlohmann_json
  PRIVATE_DEPS opencv_core opencv_imgproc opencv_photo spdlog::spdlog fmt::fmt)
