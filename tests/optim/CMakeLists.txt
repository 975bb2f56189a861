satsplat_add_test(optim losses SOURCES losses_test.cc DEPS satsplat::optim LABELS gradcheck)
satsplat_add_test(optim trainer SOURCES trainer_test.cc DEPS satsplat::optim)
satsplat_add_test(optim multiscale SOURCES multiscale_test.cc DEPS satsplat::optim)
satsplat_add_test(optim trainer_state SOURCES trainer_state_test.cc DEPS satsplat::optim)
