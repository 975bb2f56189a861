satsplat_add_test(io io SOURCES dataset_test.cc dimap_test.cc quicklook_test.cc raster_test.cc DEPS satsplat::io GDAL::GDAL)
satsplat_add_test(io model_store
  SOURCES
    hdf5_file_test.cc
    model_arrays_test.cc
    model_store_test.cc
  DEPS satsplat::io)
satsplat_add_test(io npy SOURCES npy_test.cc DEPS satsplat::io)
