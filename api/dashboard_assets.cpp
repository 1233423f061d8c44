#include "api/dashboard_assets.hpp"

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <system_error>

#include "api/content_encoding.hpp"
#include "api/dashboard_bundle.hpp"
#include "storage/sha256.hpp"

namespace fleetmap::api {
namespace {

namespace fs = std::filesystem;

// Most dashboard files are small; a bound keeps a stray huge file from being
// read into memory per request in the directory mode.
constexpr std::uintmax_t kMaxAssetBytes = 32u << 20;

bool ends_with(std::string_view text, std::string_view suffix) {
  return text.size() >= suffix.size() && text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Splits "/a/b.js" into segments and refuses anything that could step out of
// the root or name a hidden file. Returns the relative path on success.
Result<std::string> safe_relative_path(std::string_view url_path) {
  if (url_path.empty() || url_path.front() != '/') return InvalidArgument("asset path must start with '/'");
  if (url_path == "/") return std::string("index.html");
  std::string relative;
  std::size_t start = 1;
  while (start <= url_path.size()) {
    const std::size_t slash = url_path.find('/', start);
    const std::size_t end = slash == std::string_view::npos ? url_path.size() : slash;
    const std::string_view segment = url_path.substr(start, end - start);
    if (segment.empty() || segment.front() == '.') return InvalidArgument("asset path has an empty or dot segment");
    for (const char c : segment) {
      if (c == '\\' || c == '\0' || c == ':' || static_cast<unsigned char>(c) < 0x20) {
        return InvalidArgument("asset path has a forbidden character");
      }
    }
    if (!relative.empty()) relative.push_back('/');
    relative.append(segment);
    if (slash == std::string_view::npos) break;
    start = slash + 1;
  }
  return relative;
}

}  // namespace

std::string dashboard_content_type(std::string_view path) {
  static constexpr std::pair<std::string_view, std::string_view> kTypes[] = {
      {".html", "text/html; charset=utf-8"}, {".js", "application/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},   {".svg", "image/svg+xml"},
      {".png", "image/png"},                 {".ico", "image/x-icon"},
      {".txt", "text/plain; charset=utf-8"}, {".map", "application/json"},
  };
  for (const auto& [ext, type] : kTypes) {
    if (ends_with(path, ext)) return std::string(type);
  }
  return {};
}

DashboardAssets DashboardAssets::embedded() { return DashboardAssets(); }

Result<DashboardAssets> DashboardAssets::from_directory(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return NotFound("assets directory '" + dir + "' does not exist");
  const fs::path canonical = fs::canonical(dir, ec);
  if (ec) return NotFound("assets directory '" + dir + "': " + ec.message());
  DashboardAssets assets;
  assets.directory_ = canonical.string();
  return assets;
}

bool DashboardAssets::available() const { return !directory_.empty() || embedded_dashboard().built; }

std::string DashboardAssets::not_built_reason() const {
  if (available()) return {};
  const std::string_view reason = embedded_dashboard().not_built_reason;
  return reason.empty() ? std::string("the dashboard was not bundled into this build") : std::string(reason);
}

Result<ServedAsset> DashboardAssets::find(std::string_view url_path, std::string_view accept_encoding) const {
  FLEETMAP_ASSIGN_OR_RETURN(const std::string relative, safe_relative_path(url_path));
  if (directory_.empty()) {
    const DashboardAsset* asset = embedded_dashboard().find("/" + relative);
    if (asset == nullptr) return NotFound("no dashboard file " + std::string(url_path));
    ServedAsset out;
    out.content_type = std::string(asset->content_type);
    // Each encoding is its own representation, with its own strong ETag.
    if (!asset->brotli_body.empty() && accepts_encoding(accept_encoding, "br")) {
      out.body = std::string(asset->brotli_body);
      out.content_encoding = "br";
    } else if (!asset->gzip_body.empty() && accepts_encoding(accept_encoding, "gzip")) {
      out.body = std::string(asset->gzip_body);
      out.content_encoding = "gzip";
    } else {
      out.body = std::string(asset->body);
    }
    out.etag = std::string(asset->etag);
    if (!out.content_encoding.empty()) out.etag.insert(out.etag.size() - 1, "." + out.content_encoding);
    out.immutable = relative.rfind("assets/", 0) == 0;
    return out;
  }

  const std::string type = dashboard_content_type(relative);
  if (type.empty()) return NotFound("no dashboard file " + std::string(url_path) + " (unknown type)");
  std::error_code ec;
  const fs::path file = fs::weakly_canonical(fs::path(directory_) / relative, ec);
  if (ec || !fs::is_regular_file(file, ec)) return NotFound("no dashboard file " + std::string(url_path));
  // A symlink inside the folder may point outside it: compare resolved paths.
  const std::string resolved = file.string();
  if (resolved.compare(0, directory_.size(), directory_) != 0 ||
      (resolved.size() > directory_.size() && resolved[directory_.size()] != '/')) {
    return InvalidArgument("asset path resolves outside the assets directory");
  }
  const std::uintmax_t size = fs::file_size(file, ec);
  if (ec) return NotFound("no dashboard file " + std::string(url_path));
  if (size > kMaxAssetBytes) return ResourceExhausted("dashboard file is too large to serve");
  std::ifstream in(file, std::ios::binary);
  if (!in) return Unavailable("cannot read " + resolved);
  ServedAsset out;
  out.body.resize(static_cast<std::size_t>(size));
  in.read(out.body.data(), static_cast<std::streamsize>(size));
  // The file may shrink between the size check and the read (an editor saving it).
  out.body.resize(static_cast<std::size_t>(in.gcount()));
  out.content_type = type;
  out.etag = "\"" + sha256_hex(out.body) + "\"";
  // A development folder changes under the server: always revalidate.
  out.immutable = false;
  return out;
}

}  // namespace fleetmap::api
