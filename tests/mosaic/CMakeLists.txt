satsplat_add_test(mosaic mosaic SOURCES mosaic_test.cc DEPS satsplat::mosaic satsplat::io GDAL::GDAL)
