# One place for warnings and per-target options; applied PRIVATE so that
# consumers of a library never inherit them.
function(fleetmap_target_options target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wold-style-cast
    -Wcast-align -Woverloaded-virtual -Wnull-dereference -Wdouble-promotion
    -Wformat=2 -Wimplicit-fallthrough)
  # Includes are rooted at the repository: #include "storage/tile_codec.hpp".
  # Installed, the same paths are rooted at include/fleetmap (cmake/Install.cmake).
  target_include_directories(${target} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
endfunction()

# A library per top-level folder, with a namespaced alias fleetmap::<name>.
function(fleetmap_add_library name)
  add_library(fleetmap_${name} ${ARGN})
  add_library(fleetmap::${name} ALIAS fleetmap_${name})
  fleetmap_target_options(fleetmap_${name})
  set_target_properties(fleetmap_${name} PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()
