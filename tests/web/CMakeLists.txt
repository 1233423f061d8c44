# The dashboard (web/, issue 5): its server routes (GoogleTest, always), its
# pure front-end modules (node --test) and the page itself in a real headless
# Chromium against a running `fleetmap serve` (playwright-core). The node
# tests exist when the dashboard is bundled (cmake/WebDashboard.cmake).
fleetmap_add_test(web_dashboard_routes_tests
  SOURCES dashboard_routes_test.cpp
  LIBS fleetmap::api fleetmap::storage PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
target_compile_definitions(web_dashboard_routes_tests PRIVATE
  FLEETMAP_DASHBOARD_BUILT=$<BOOL:${FLEETMAP_DASHBOARD_BUILT}>)

if(FLEETMAP_DASHBOARD_BUILT)
  set(_web_unit_tests colors format pcd tile_index)
  list(TRANSFORM _web_unit_tests PREPEND "${PROJECT_SOURCE_DIR}/web/test/")
  list(TRANSFORM _web_unit_tests APPEND ".test.mjs")
  add_test(NAME web_unit_tests COMMAND "${FLEETMAP_NODE_EXECUTABLE}" --test ${_web_unit_tests})
  set_tests_properties(web_unit_tests PROPERTIES TIMEOUT 60)

  # Skips (exit 77) only when no chromium is installed; tools/setup.sh installs it.
  add_test(NAME web_dashboard_e2e
    COMMAND "${FLEETMAP_NODE_EXECUTABLE}" "${CMAKE_CURRENT_SOURCE_DIR}/dashboard_e2e.mjs")
  set_tests_properties(web_dashboard_e2e PROPERTIES
    TIMEOUT 240
    SKIP_RETURN_CODE 77
    # The page is built into fleetmap; a fresh build must have bundled it first.
    ENVIRONMENT "FLEETMAP_BIN=$<TARGET_FILE:fleetmap>;FLEETMAP_WEB_NODE_MODULES=${FLEETMAP_WEB_NODE_MODULES};FLEETMAP_WEB_OUT=${CMAKE_CURRENT_BINARY_DIR}")
else()
  message(STATUS "tests/web: the dashboard is not bundled, so its browser test is not registered")
endif()
