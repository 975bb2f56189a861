satsplat_add_test(splat rasterizer SOURCES rasterizer_test.cc DEPS satsplat::splat)
satsplat_add_test(splat rasterizer_grad SOURCES rasterizer_grad_test.cc DEPS satsplat::splat LABELS gradcheck)
satsplat_add_test(splat image_formation SOURCES image_formation_test.cc DEPS satsplat::splat)
satsplat_add_test(splat image_formation_grad SOURCES image_formation_grad_test.cc DEPS satsplat::splat
                  LABELS gradcheck)
