# Autoware's divided point-cloud map (docs/autoware.md): its YAML files,
# export from and import into a map store. fleetmap::autoware.
fleetmap_add_library(autoware
  autoware_layout.cpp
  autoware_export.cpp
  autoware_import.cpp
)
target_link_libraries(fleetmap_autoware
  PUBLIC fleetmap::mapserver fleetmap::storage
  PRIVATE yaml-cpp)
