satsplat_add_test(splat rasterizer SOURCES rasterizer_test.cc DEPS satsplat::splat)
