satsplat_add_test(util util SOURCES atomic_file_test.cc memory_test.cc quantile_test.cc time_test.cc DEPS satsplat::util)
satsplat_add_test(util rng SOURCES rng_test.cc DEPS satsplat::util)
satsplat_add_test(util folder_lock SOURCES folder_lock_test.cc DEPS satsplat::util)
satsplat_add_test(util process_temp_dir SOURCES process_temp_dir_test.cc DEPS satsplat::util)
