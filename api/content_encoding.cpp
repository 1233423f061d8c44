#include "api/content_encoding.hpp"

#include <cstdlib>
#include <string>

#include <httplib.h>
#include <zlib.h>

namespace fleetmap::api {

namespace {

constexpr int kGzipLevel = 6;       // zlib's default: most of the gain of 9 at a third of the cost
constexpr int kGzipWindowBits = 15 + 16;  // +16: gzip framing instead of raw zlib

bool gzip(const std::string& in, std::string& out) {
  z_stream zs{};
  if (deflateInit2(&zs, kGzipLevel, Z_DEFLATED, kGzipWindowBits, 8, Z_DEFAULT_STRATEGY) != Z_OK) return false;
  out.resize(deflateBound(&zs, static_cast<uLong>(in.size())));
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  zs.avail_in = static_cast<uInt>(in.size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return rc == Z_STREAM_END;
}

}  // namespace

bool accepts_encoding(std::string_view header, std::string_view coding) {
  std::size_t start = 0;
  while (start < header.size()) {
    std::size_t end = header.find(',', start);
    if (end == std::string_view::npos) end = header.size();
    std::string_view item = header.substr(start, end - start);
    start = end + 1;
    while (!item.empty() && item.front() == ' ') item.remove_prefix(1);
    const std::size_t semi = item.find(';');
    std::string_view name = item.substr(0, semi);
    while (!name.empty() && name.back() == ' ') name.remove_suffix(1);
    if (name != coding) continue;
    if (semi == std::string_view::npos) return true;
    const std::string_view params = item.substr(semi + 1);
    const std::size_t q = params.find("q=");
    if (q == std::string_view::npos) return true;
    return std::strtod(std::string(params.substr(q + 2)).c_str(), nullptr) > 0.0;
  }
  return false;
}

void compress_json_response(const httplib::Request& req, httplib::Response& res, std::size_t min_bytes) {
  if (res.body.size() < min_bytes || res.has_header("Content-Encoding")) return;
  if (res.get_header_value("Content-Type") != "application/json") return;
  // The server's own type tag; any other spelling makes cpp-httplib leave the body alone.
  constexpr const char* kUncompressedByHttplib = "application/json; charset=utf-8";
  // Response headers are a multimap: replace, do not add a second value.
  auto replace_header = [&res](const char* name, const char* value) {
    res.headers.erase(name);
    res.set_header(name, value);
  };
  replace_header("Vary", "Accept-Encoding");
  if (!accepts_encoding(req.get_header_value("Accept-Encoding"), "gzip")) {
    replace_header("Content-Type", kUncompressedByHttplib);
    return;
  }
  std::string compressed;
  if (!gzip(res.body, compressed)) return;  // send it as it is (httplib may compress it)
  res.body = std::move(compressed);
  replace_header("Content-Type", kUncompressedByHttplib);
  replace_header("Content-Encoding", "gzip");
}

}  // namespace fleetmap::api
