// How a failed Status becomes an HTTP response: one status code per canonical
// code (storage/status.hpp explains the choice) and one JSON error body shape
// that every endpoint shares:
//   {"error": {"code": "NOT_FOUND", "message": "tile (3,4) has no head"}}
#pragma once

#include <string>

#include "storage/status.hpp"

namespace fleetmap::api {

// InvalidArgument/OutOfRange -> 400, Unauthenticated -> 401, PermissionDenied -> 403,
// NotFound -> 404, AlreadyExists/Aborted/FailedPrecondition -> 409,
// ResourceExhausted -> 413, Unimplemented -> 501, Unavailable -> 503, else 500.
int http_status_for(StatusCode code);

// The status-code name carried in error bodies ("NOT_FOUND"); for codes made up
// by the HTTP layer itself (e.g. 405, 413 from the parser) see error_code_for_http.
const char* error_code_for_http(int http_status);

// {"error": {"code": ..., "message": ...}} serialised.
std::string error_body(const std::string& code, const std::string& message);
std::string error_body(const Status& status);

}  // namespace fleetmap::api
