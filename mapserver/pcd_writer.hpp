// PcdWriter: streams points into a binary PCD (x y z [intensity] [extra
// fields]) without knowing the count in advance. The project's one PCD
// writer: map export, dataset clouds and scans (tools/dataset/pcd_io) and the
// HTTP tile download (api/pcd_writer) all go through it.
//
// The header is written first with fixed-width WIDTH / POINTS placeholders
// (space padded, which PCL's and our reader accept) and rewritten in place by
// finish(). Two sinks:
//  - a file (create): output goes to "<path>.partial" and is renamed onto
//    `path` only by a successful finish(), so a failed export never leaves a
//    half file that looks complete;
//  - memory (create_in_memory): the PCD is built in a std::string that
//    release_bytes() hands over after finish(); finish() puts the exact
//    counts (no padding) into its header.
#pragma once

#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "mapserver/point_stream.hpp"

namespace fleetmap {

// A per-point field written after x y z [intensity], e.g. a scan's ring (U2)
// and time (F4). Values are passed as double and converted to the field's type
// (integers are truncated toward zero), which is exact for any F4 / U2 / I4.
struct PcdExtraField {
  std::string name;
  char type = 'F';         // 'F' float, 'U' unsigned, 'I' signed
  std::uint32_t size = 4;  // F: 4|8, U/I: 1|2|4|8
};

struct PcdWriterSettings {
  // x, y, z as F8 (for UTM or far-from-origin coordinates) or F4.
  bool double_xyz = false;
  bool with_intensity = true;
  std::vector<PcdExtraField> extra_fields;  // their values go through write(points, extra_values, n)
  std::vector<std::string> comments;        // written as "# ..." lines after the first
  std::string viewpoint = "0 0 0 1 0 0 0";  // tx ty tz qw qx qy qz (PCL's sensor origin / orientation)
  std::size_t buffer_bytes = std::size_t{1} << 20;
  std::size_t reserve_points = 0;  // in-memory sink: rows to reserve up front
};

class PcdWriter {
 public:
  // Bad settings (unknown type/size, a field named twice, a newline in a
  // comment) are kInvalidArgument; an uncreatable file too.
  static Result<std::unique_ptr<PcdWriter>> create(const std::string& path, const PcdWriterSettings& settings);
  static Result<std::unique_ptr<PcdWriter>> create_in_memory(const PcdWriterSettings& settings);
  ~PcdWriter();  // removes the partial file unless finish() succeeded
  PcdWriter(const PcdWriter&) = delete;
  PcdWriter& operator=(const PcdWriter&) = delete;

  // Only when the settings have no extra fields.
  Status write(const SourcePoint* points, std::size_t n);
  // `extra_values` holds n rows of extra_fields.size() values, row after row.
  Status write(const SourcePoint* points, const double* extra_values, std::size_t n);
  // Fixes the counts and flushes; for a file also closes and renames it into place.
  Status finish();
  // In-memory sink, after a successful finish(): the whole PCD (moved out).
  std::string release_bytes();

  std::uint64_t points_written() const { return points_; }
  std::uint64_t bytes_written() const { return bytes_; }

 private:
  PcdWriter() = default;
  Status init(const PcdWriterSettings& settings);
  Status flush_buffer();
  Status write_rows(const SourcePoint* points, const double* extra_values, std::size_t n);

  PcdWriterSettings settings_;
  bool in_memory_ = false;
  std::string memory_;  // in-memory sink: the PCD so far
  std::string path_;
  std::string partial_path_;
  std::FILE* file_ = nullptr;
  std::size_t width_pos_ = 0;   // byte offsets of the count placeholders
  std::size_t points_pos_ = 0;
  std::size_t row_bytes_ = 0;
  std::vector<std::uint8_t> buffer_;
  std::size_t used_ = 0;
  std::uint64_t points_ = 0;
  std::uint64_t bytes_ = 0;
  bool finished_ = false;
};

}  // namespace fleetmap
