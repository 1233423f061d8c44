#include "tools/partial_output_file.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace fleetmap::tools {

PartialOutputFile::PartialOutputFile(std::string path)
    : path_(std::move(path)), partial_path_(path_ + ".partial"), out_(partial_path_, std::ios::binary) {}

PartialOutputFile::~PartialOutputFile() {
  if (committed_) return;
  out_.close();
  std::remove(partial_path_.c_str());
}

Status PartialOutputFile::status() const {
  if (!out_.is_open()) return InvalidArgument("cannot write " + partial_path_ + " (for " + path_ + ")");
  return Status::Ok();
}

Status PartialOutputFile::commit() {
  out_.flush();
  const bool written = static_cast<bool>(out_);
  out_.close();
  if (!written || out_.fail()) return Internal("writing " + partial_path_ + " failed");
  if (std::rename(partial_path_.c_str(), path_.c_str()) != 0) {
    return Internal("cannot rename " + partial_path_ + " to " + path_ + ": " + std::strerror(errno));
  }
  committed_ = true;
  return Status::Ok();
}

}  // namespace fleetmap::tools
