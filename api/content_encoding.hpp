// Content negotiation for response bodies.
//
// Why JSON is compressed here and not by cpp-httplib: the Debian build of
// cpp-httplib 0.11 is compiled with brotli and compresses every exact
// "application/json" body at brotli's top quality whenever a browser offers
// "br"; a 500-entry change feed then takes 2 s instead of 0.13 s. gzip at a
// middle level costs a few milliseconds and shrinks JSON about as well.
#pragma once

#include <cstddef>
#include <string_view>

namespace httplib {
struct Request;
struct Response;
}  // namespace httplib

namespace fleetmap::api {

// True when an Accept-Encoding header allows `coding`: listed, and q > 0 when
// weighted (RFC 9110 section 12.5.3).
bool accepts_encoding(std::string_view accept_encoding, std::string_view coding);

// Gzips a JSON response body of at least `min_bytes` when the request accepts
// gzip, and marks it so that cpp-httplib does not compress it again.
// Leaves every other response as it is.
void compress_json_response(const httplib::Request& req, httplib::Response& res, std::size_t min_bytes = 1024);

}  // namespace fleetmap::api
