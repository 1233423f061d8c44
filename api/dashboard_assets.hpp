// Where `fleetmap serve` finds the dashboard's files: the bundle embedded at
// build time (api/dashboard_bundle.hpp, the default) or a directory of the same
// layout (index.html + assets/) given with `--assets DIR`, read on every
// request so that a front-end developer sees a rebuild without a restart.
//
// Thread safety: find() is const and safe to call from many threads.
#pragma once

#include <string>
#include <string_view>

#include "storage/status.hpp"

namespace fleetmap::api {

struct ServedAsset {
  std::string content_type;
  std::string etag;  // strong, quoted
  std::string body;
  std::string content_encoding;  // "", "gzip" or "br": how `body` is encoded
  // Content-hashed bundle names never change content: cacheable forever.
  bool immutable = false;
};

class DashboardAssets {
 public:
  // The embedded bundle (possibly empty: see not_built_reason()).
  static DashboardAssets embedded();
  // kNotFound when `dir` is not a directory.
  static Result<DashboardAssets> from_directory(const std::string& dir);

  // False when the binary was built without the dashboard and no directory was given.
  bool available() const;
  std::string not_built_reason() const;

  // `url_path` as requested ("/" means "/index.html"). kNotFound for a path
  // that names no file, kInvalidArgument for one that tries to leave the root
  // (".." segments, backslashes, NUL, dot files) or escapes it via a symlink.
  // `accept_encoding`: the request's Accept-Encoding, to pick a pre-compressed variant.
  Result<ServedAsset> find(std::string_view url_path, std::string_view accept_encoding = {}) const;

 private:
  DashboardAssets() = default;
  std::string directory_;  // empty: the embedded bundle
};

// Content-Type by file extension; an empty string when unknown
// (the directory source refuses such files rather than guessing).
std::string dashboard_content_type(std::string_view path);

}  // namespace fleetmap::api
