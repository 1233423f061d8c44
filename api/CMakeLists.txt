fleetmap_add_library(api
  access_log.cpp
  api_server.cpp
  bounded_http_server.cpp
  auth.cpp
  blob_cache.cpp
  content_encoding.cpp
  dashboard_assets.cpp
  http_error.cpp
  http_transport.cpp
  json_io.cpp
  map_catalog.cpp
  metrics.cpp
  openapi.cpp
  pcd_writer.cpp
  percent_encoding.cpp
  read_router.cpp
  report_uploader.cpp
  route_context.cpp
  routes_dashboard.cpp
  routes_meta.cpp
  routes_overview.cpp
  routes_read.cpp
  routes_repair_confirmation.cpp
  routes_validity_override.cpp
  routes_write.cpp
  tile_cache.cpp
  tile_client.cpp
  tile_query.cpp
  validity_backlog_sweeper.cpp
)
target_link_libraries(fleetmap_api
  PUBLIC fleetmap::mapserver nlohmann_json::nlohmann_json
  PRIVATE PkgConfig::HTTPLIB spdlog::spdlog SQLite::SQLite3 ZLIB::ZLIB)
# The dashboard bundle (web/), embedded at build time (cmake/WebDashboard.cmake).
fleetmap_embed_dashboard(fleetmap_api)

# The repair engine's map on a server (`fleetmap repair --server`): glue
# between api's HTTP client and repair's RepairMap interface, in its own small
# library so that the server and the robot-side client do not link repair.
fleetmap_add_library(api_repair remote_repair_map.cpp)
target_link_libraries(fleetmap_api_repair PUBLIC fleetmap::api fleetmap::repair PRIVATE nlohmann_json::nlohmann_json)
