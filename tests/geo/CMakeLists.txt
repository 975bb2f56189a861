satsplat_add_test(geo geo SOURCES rpc_test.cc frame_test.cc affine_test.cc sun_test.cc
                  DEPS satsplat::geo satsplat::io GDAL::GDAL)
