// PcdWriter: streams points into a binary PCD file without knowing the count
// in advance.
//
// The header is written first with fixed-width WIDTH / POINTS placeholders
// (space padded, which PCL's and our reader accept) and rewritten in place by
// finish(). Output goes to "<path>.partial" and is renamed onto `path` only by
// a successful finish(), so a failed export never leaves a half file that
// looks complete.
#pragma once

#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "mapserver/point_stream.hpp"

namespace fleetmap {

struct PcdWriterSettings {
  // x, y, z as F8 (for UTM or far-from-origin coordinates) or F4.
  bool double_xyz = false;
  bool with_intensity = true;
  std::vector<std::string> comments;  // written as "# ..." lines after the first
  std::size_t buffer_bytes = std::size_t{1} << 20;
};

class PcdWriter {
 public:
  static Result<std::unique_ptr<PcdWriter>> create(const std::string& path, const PcdWriterSettings& settings);
  ~PcdWriter();  // removes the partial file unless finish() succeeded
  PcdWriter(const PcdWriter&) = delete;
  PcdWriter& operator=(const PcdWriter&) = delete;

  Status write(const SourcePoint* points, std::size_t n);
  // Fixes the counts, flushes, closes and renames into place.
  Status finish();

  std::uint64_t points_written() const { return points_; }
  std::uint64_t bytes_written() const { return bytes_; }

 private:
  PcdWriter() = default;
  Status flush_buffer();

  PcdWriterSettings settings_;
  std::string path_;
  std::string partial_path_;
  std::FILE* file_ = nullptr;
  long width_pos_ = 0;
  long points_pos_ = 0;
  std::size_t row_bytes_ = 0;
  std::vector<std::uint8_t> buffer_;
  std::size_t used_ = 0;
  std::uint64_t points_ = 0;
  std::uint64_t bytes_ = 0;
  bool finished_ = false;
};

}  // namespace fleetmap
