// Percent-encoding (RFC 3986 section 2.1) of text for a URI query or a
// header value: the unreserved characters stay, every other byte becomes
// %XX (upper-case hex).
#pragma once

#include <string>

namespace fleetmap::api {

std::string percent_encode(const std::string& text);

}  // namespace fleetmap::api
