// PartialDirectory: an importer's OUT.partial directory, removed unless the
// import completed and released it (nothing half-written is left behind).
#pragma once

#include <filesystem>
#include <string>
#include <system_error>
#include <utility>

namespace fleetmap::dataset {

class PartialDirectory {
 public:
  explicit PartialDirectory(std::string path) : path_(std::move(path)) {}
  PartialDirectory(const PartialDirectory&) = delete;
  PartialDirectory& operator=(const PartialDirectory&) = delete;
  ~PartialDirectory() {
    if (!released_) {
      std::error_code ec;
      std::filesystem::remove_all(path_, ec);
    }
  }
  void release() { released_ = true; }

 private:
  std::string path_;
  bool released_ = false;
};

}  // namespace fleetmap::dataset
