// The operator dashboard's files (web/), embedded into the binary at build
// time: cmake/WebDashboard.cmake bundles web/ with esbuild and generates the
// source that defines embedded_dashboard() (web/scripts/build.mjs). When node
// or npm was missing at configure time, the generated source defines an empty
// bundle whose not_built_reason says why, and / tells the operator so.
#pragma once

#include <cstddef>
#include <string_view>

namespace fleetmap::api {

struct DashboardAsset {
  std::string_view path;          // URL path, e.g. "/index.html", "/assets/app-3F2A.js"
  std::string_view content_type;  // e.g. "text/javascript; charset=utf-8"
  std::string_view etag;          // strong ETag: quoted SHA-256 of the body
  std::string_view body;
  // The body compressed at build time (empty: not worth it, or a text/* type
  // that cpp-httplib compresses per response itself).
  std::string_view gzip_body;
  std::string_view brotli_body;
};

struct DashboardBundle {
  bool built = false;
  std::string_view not_built_reason;
  const DashboardAsset* assets = nullptr;
  std::size_t count = 0;

  // nullptr when no asset has this path.
  const DashboardAsset* find(std::string_view path) const {
    for (std::size_t i = 0; i < count; ++i) {
      if (assets[i].path == path) return &assets[i];
    }
    return nullptr;
  }
};

// Defined in the generated source (build dir, web/dashboard_bundle.cpp).
const DashboardBundle& embedded_dashboard();

}  // namespace fleetmap::api
