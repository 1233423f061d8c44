# The Debian package: `cpack --config build/CPackConfig.cmake` (or
# tools/package_deb.sh) writes fleetmap_VERSION_amd64.deb with the binary
# (component runtime of cmake/Install.cmake), the systemd unit for
# `fleetmap serve` and its system user (packaging/). Depends is computed by
# dpkg-shlibdeps from the libraries the binary links. The SDK (component
# development) is not in it: integrators use `cmake --install` (docs/sdk.md).
install(FILES "${PROJECT_SOURCE_DIR}/packaging/fleetmap-serve.service"
        DESTINATION lib/systemd/system COMPONENT runtime)
install(FILES "${PROJECT_SOURCE_DIR}/packaging/fleetmap.sysusers"
        DESTINATION lib/sysusers.d RENAME fleetmap.conf COMPONENT runtime)
install(FILES "${PROJECT_SOURCE_DIR}/README.md" "${PROJECT_SOURCE_DIR}/docs/sdk.md"
        DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT runtime)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME fleetmap)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "fleet-shared point-cloud map server, localizer and repair engine")
set(CPACK_PACKAGE_DESCRIPTION "fleetmap keeps one georeferenced, versioned point-cloud map of an area as \
tiles, serves it over HTTP (fleetmap serve), localizes robots on it and repairs the tiles their reports flag.")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
# Only the runtime component: BUILD_DIR;PROJECT;COMPONENT;SUBDIRECTORY.
set(CPACK_INSTALL_CMAKE_PROJECTS "${PROJECT_BINARY_DIR};${PROJECT_NAME};runtime;/")
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)  # fleetmap_VERSION_ARCH.deb
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "fleetmap developers <fleetmap@localhost>")
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# The maintainer scripts only create the system user and reload systemd.
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "systemd")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    "${PROJECT_SOURCE_DIR}/packaging/postinst;${PROJECT_SOURCE_DIR}/packaging/prerm;${PROJECT_SOURCE_DIR}/packaging/postrm")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION ON)
include(CPack)
