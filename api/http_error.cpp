#include "api/http_error.hpp"

#include <nlohmann/json.hpp>

namespace fleetmap::api {

int http_status_for(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return 200;
    case StatusCode::kInvalidArgument:
    case StatusCode::kOutOfRange: return 400;
    case StatusCode::kUnauthenticated: return 401;
    case StatusCode::kPermissionDenied: return 403;
    case StatusCode::kNotFound: return 404;
    case StatusCode::kAlreadyExists:
    case StatusCode::kAborted:
    case StatusCode::kFailedPrecondition: return 409;
    case StatusCode::kResourceExhausted: return 413;
    case StatusCode::kUnimplemented: return 501;
    case StatusCode::kUnavailable: return 503;
    case StatusCode::kDataLoss:
    case StatusCode::kInternal: return 500;
  }
  return 500;
}

const char* error_code_for_http(int http_status) {
  switch (http_status) {
    case 400: return "INVALID_ARGUMENT";
    case 401: return "UNAUTHENTICATED";
    case 403: return "PERMISSION_DENIED";
    case 404: return "NOT_FOUND";
    case 405: return "METHOD_NOT_ALLOWED";
    case 409: return "ABORTED";
    case 413: return "PAYLOAD_TOO_LARGE";
    case 414: return "URI_TOO_LONG";
    case 416: return "RANGE_NOT_SATISFIABLE";
    case 501: return "UNIMPLEMENTED";
    case 503: return "UNAVAILABLE";
    default: return http_status >= 500 ? "INTERNAL" : "INVALID_ARGUMENT";
  }
}

std::string error_body(const std::string& code, const std::string& message) {
  nlohmann::json body;
  body["error"] = {{"code", code}, {"message", message}};
  // Replace invalid UTF-8 (a message may quote bytes a client sent) instead of throwing.
  return body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

std::string error_body(const Status& status) { return error_body(status_code_name(status.code()), status.message()); }

}  // namespace fleetmap::api
