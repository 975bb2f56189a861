# satsplat_render: views of a model at the paper's novel cameras, a sun given as angles or a time, a training
# image's own camera and radiometry; rendered in pixel tiles; PNG and ortho altitude GeoTIFF output
# (docs/architecture.md, "Modules and layering").
satsplat_add_library(render
  SOURCES novel_views.cc view_render.cc view_output.cc
  PUBLIC_DEPS satsplat::io satsplat::geo satsplat::splat satsplat::util Eigen3::Eigen
  PRIVATE_DEPS OpenMP::OpenMP_CXX)
