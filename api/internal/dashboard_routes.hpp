// Registration of the routes that serve and feed the operator dashboard:
// its files at / (api/routes_dashboard.cpp), the compact tile overview with
// validity joined (api/routes_overview.cpp) and the operator's validity
// override (api/routes_validity_override.cpp). Private to api/.
#pragma once

#include "api/internal/route_context.hpp"

namespace fleetmap::api::internal {

// kNotFound when settings.assets_dir names no directory.
Status register_dashboard_routes(RouteTable& routes, ServerState& state);
void register_overview_routes(RouteTable& routes, ServerState& state);
void register_validity_override_routes(RouteTable& routes, ServerState& state);

}  // namespace fleetmap::api::internal
