// An output file written under PATH.partial and renamed onto PATH only when
// the run completes, so a failed or interrupted run never leaves a partial
// result under the final name (a trajectory that looks complete but ends
// early). The destructor removes an uncommitted partial file.
#pragma once

#include <fstream>
#include <string>

#include "storage/status.hpp"

namespace fleetmap::tools {

class PartialOutputFile {
 public:
  explicit PartialOutputFile(std::string path);
  ~PartialOutputFile();
  PartialOutputFile(const PartialOutputFile&) = delete;
  PartialOutputFile& operator=(const PartialOutputFile&) = delete;

  // kInvalidArgument when the partial file could not be created.
  Status status() const;
  std::ofstream& stream() { return out_; }
  const std::string& partial_path() const { return partial_path_; }
  // Flushes, closes and renames onto the final path.
  Status commit();

 private:
  std::string path_, partial_path_;
  std::ofstream out_;
  bool committed_ = false;
};

}  // namespace fleetmap::tools
