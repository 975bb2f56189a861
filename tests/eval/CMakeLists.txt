satsplat_add_test(eval eval SOURCES dsm_metrics_test.cc DEPS satsplat::eval)
