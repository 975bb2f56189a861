satsplat_add_library(util
  SOURCES atomic_file.cc folder_lock.cc interrupt.cc logging.cc memory.cc rng.cc time.cc
  PUBLIC_DEPS fmt::fmt
  PRIVATE_DEPS spdlog::spdlog)
