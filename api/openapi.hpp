// The OpenAPI 3.0 description of the HTTP API, served at /api/v1/openapi.json.
// Every route's operationId is also its `route` label in /metrics, and a test
// checks that each registered route is described here.
#pragma once

#include <string>

namespace fleetmap::api {

const std::string& openapi_document();

}  // namespace fleetmap::api
