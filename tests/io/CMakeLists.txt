satsplat_add_test(io io SOURCES dataset_test.cc quicklook_test.cc raster_test.cc DEPS satsplat::io GDAL::GDAL)
