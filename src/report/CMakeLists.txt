# satsplat_report: the HTML report of a tile job or a regional run (`satsplat report OUT`; docs/formats.md).
satsplat_add_library(report
  SOURCES report.cc
  PUBLIC_DEPS satsplat::util
  PRIVATE_DEPS satsplat::io satsplat::eval nlohmann_json::nlohmann_json fmt::fmt)
