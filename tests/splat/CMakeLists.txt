satsplat_add_test(splat rasterizer SOURCES rasterizer_test.cc DEPS satsplat::splat)
satsplat_add_test(splat rasterizer_grad SOURCES rasterizer_grad_test.cc DEPS satsplat::splat LABELS gradcheck)
