satsplat_add_test(compute backend_choice SOURCES backend_choice_test.cc DEPS satsplat::compute satsplat::util)
