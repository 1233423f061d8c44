# `cmake --install`: the fleetmap binary (component runtime) and the SDK
# (component development): the static libraries, their headers under
# include/fleetmap with the paths the sources use ("localizer/ukf.hpp"), and
# fleetmapConfig.cmake so that find_package(fleetmap) gives fleetmap::<name>.
# docs/sdk.md shows how an integrator uses it (examples/robot_integration).
#
# The libraries are static: a consumer links every dependency they use
# internally too, so the config finds them again (cmake/fleetmapDependencies.cmake).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(FLEETMAP_INSTALL_INCLUDEDIR "${CMAKE_INSTALL_INCLUDEDIR}/fleetmap")
set(FLEETMAP_INSTALL_CMAKEDIR "${CMAKE_INSTALL_LIBDIR}/cmake/fleetmap")

# The SDK's libraries (fleetmap_<name> -> fleetmap::<name>). mapserver_ply is
# left out: it is the binary's PLY adapter and would make every consumer find PCL.
# A fleetmap library that one of these links (even PRIVATE: they are static)
# must be listed here too, and a new third-party one needs its find_dependency
# in cmake/fleetmapDependencies.cmake (tests/tools/sdk_example_test catches both).
set(FLEETMAP_SDK_LIBRARIES storage mapserver localizer repair api api_repair sensors dataset sim)
set(_fleetmap_sdk_targets "")
foreach(name IN LISTS FLEETMAP_SDK_LIBRARIES)
  set_target_properties(fleetmap_${name} PROPERTIES EXPORT_NAME ${name})
  target_include_directories(fleetmap_${name} PUBLIC $<INSTALL_INTERFACE:${FLEETMAP_INSTALL_INCLUDEDIR}>)
  list(APPEND _fleetmap_sdk_targets fleetmap_${name})
endforeach()

install(TARGETS fleetmap RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)
install(TARGETS ${_fleetmap_sdk_targets} EXPORT fleetmapTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT development
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT development)

# Headers keep their folder: include/fleetmap/localizer/ukf.hpp,
# include/fleetmap/tools/dataset/dataset_reader.hpp. internal/ stays private.
foreach(dir storage mapserver localizer repair api sensors tools/dataset tools/sim)
  get_filename_component(parent "${dir}" DIRECTORY)
  install(DIRECTORY "${PROJECT_SOURCE_DIR}/${dir}" DESTINATION "${FLEETMAP_INSTALL_INCLUDEDIR}/${parent}"
          COMPONENT development
          FILES_MATCHING PATTERN "*.hpp"
          PATTERN "internal" EXCLUDE
          PATTERN "ply_reader.hpp" EXCLUDE)
endforeach()

install(EXPORT fleetmapTargets NAMESPACE fleetmap:: DESTINATION ${FLEETMAP_INSTALL_CMAKEDIR} COMPONENT development)
configure_package_config_file("${PROJECT_SOURCE_DIR}/cmake/fleetmapConfig.cmake.in"
                              "${PROJECT_BINARY_DIR}/cmake/fleetmapConfig.cmake"
                              INSTALL_DESTINATION ${FLEETMAP_INSTALL_CMAKEDIR})
# 0.x: a minor release may break the API, so only the same minor is compatible.
write_basic_package_version_file("${PROJECT_BINARY_DIR}/cmake/fleetmapConfigVersion.cmake"
                                 VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES "${PROJECT_BINARY_DIR}/cmake/fleetmapConfig.cmake"
              "${PROJECT_BINARY_DIR}/cmake/fleetmapConfigVersion.cmake"
              "${PROJECT_SOURCE_DIR}/cmake/fleetmapDependencies.cmake"
        DESTINATION ${FLEETMAP_INSTALL_CMAKEDIR} COMPONENT development)
