# Modules, bottom to top; a module never includes from one above it (docs/architecture.md).
add_subdirectory(util)
add_subdirectory(splat)
add_subdirectory(geo)
add_subdirectory(io)
add_subdirectory(eval)
add_subdirectory(synth)
add_subdirectory(optim)
add_subdirectory(photogrammetry)
