# HDF5 (the model store): Debian's serial libhdf5-dev 1.10. CMake >= 3.19 gives the HDF5::HDF5 target.
find_package(HDF5 REQUIRED COMPONENTS C)
if(TARGET HDF5::HDF5)
  set(SATSPLAT_HDF5_LIBS HDF5::HDF5)
else()
  add_library(satsplat_hdf5_c INTERFACE)
  target_include_directories(satsplat_hdf5_c INTERFACE ${HDF5_C_INCLUDE_DIRS} ${HDF5_INCLUDE_DIRS})
  target_link_libraries(satsplat_hdf5_c INTERFACE ${HDF5_C_LIBRARIES})
  target_compile_definitions(satsplat_hdf5_c INTERFACE ${HDF5_C_DEFINITIONS})
  set(SATSPLAT_HDF5_LIBS satsplat_hdf5_c)
endif()

satsplat_add_library(io
  SOURCES
    arrays_hdf5.cc
    bitmap_font.cc
    dataset.cc
    dataset_report.cc
    dimap.cc
    hdf5_file.cc
    model_arrays.cc
    model_hdf5.cc
    model_ply.cc
    model_schema.cc
    model_stream.cc
    npy.cc
    quicklook.cc
    raster.cc
    satnerf_json.cc
  PUBLIC_DEPS satsplat::geo satsplat::splat satsplat::util nlohmann_json::nlohmann_json
  PRIVATE_DEPS GDAL::GDAL ${SATSPLAT_HDF5_LIBS})
