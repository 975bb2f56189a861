satsplat_add_library(io
  SOURCES dataset.cc dataset_report.cc quicklook.cc raster.cc satnerf_json.cc
  PUBLIC_DEPS satsplat::geo satsplat::util nlohmann_json::nlohmann_json
  PRIVATE_DEPS GDAL::GDAL)
