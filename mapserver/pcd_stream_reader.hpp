// PcdStreamReader: reads a PCD file's x, y, z (and intensity, if present)
// point by point without holding the file.
//
// - ascii and binary stream through one fixed buffer (Settings::buffer_bytes),
//   so memory does not grow with the file.
// - binary_compressed stores the payload field by field (all x, then all y
//   ...) in one LZF block, so it cannot stream: its decompressed payload is
//   held (points * row bytes) for the life of the reader.
// Any field order, types (F4/F8/I*/U*) and extra fields are accepted; x, y, z
// must exist with COUNT 1. Errors are explicit: a wrong or inconsistent
// header and missing fields are kInvalidArgument; a file shorter than its
// header says is kDataLoss (an ascii POINTS its data bytes cannot hold is
// found at open, before anyone reserves for it); data beyond the declared
// points is kInvalidArgument (the header lies about the count).
#pragma once

#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "mapserver/pcd_format.hpp"
#include "mapserver/point_stream.hpp"

namespace fleetmap {

class PcdStreamReader final : public PointStream {
 public:
  struct Settings {
    std::size_t buffer_bytes = std::size_t{4} << 20;  // ascii / binary read buffer
    std::size_t max_compressed_payload_bytes = std::size_t{8} << 30;
  };

  static Result<std::unique_ptr<PcdStreamReader>> open(const std::string& path, const Settings& settings);
  static Result<std::unique_ptr<PcdStreamReader>> open(const std::string& path) { return open(path, Settings{}); }
  ~PcdStreamReader() override;

  const PcdHeader& header() const { return header_; }
  const PointStreamInfo& info() const override { return info_; }
  Result<std::size_t> read(SourcePoint* out, std::size_t capacity) override;
  std::uint64_t bytes_consumed() const override { return bytes_consumed_; }

 private:
  struct FieldRef {
    std::size_t offset = 0;  // in a binary row
    char type = 'F';
    std::uint32_t size = 4;
    std::size_t column = 0;  // first ascii token of the field
    std::size_t stride = 0;  // binary_compressed: bytes between two points' values
  };

  PcdStreamReader() = default;
  Status init_compressed();
  Result<std::size_t> read_binary(SourcePoint* out, std::size_t capacity);
  Result<std::size_t> read_ascii(SourcePoint* out, std::size_t capacity);
  Result<std::size_t> read_compressed(SourcePoint* out, std::size_t capacity);
  Status check_no_trailing_ascii();

  Settings settings_;
  std::FILE* file_ = nullptr;
  PcdHeader header_;
  PointStreamInfo info_;
  FieldRef x_, y_, z_;
  std::optional<FieldRef> intensity_;
  std::size_t ascii_tokens_per_row_ = 0;
  std::uint64_t points_done_ = 0;
  std::uint64_t bytes_consumed_ = 0;
  std::uint64_t ascii_line_ = 0;
  std::vector<std::uint8_t> buffer_;      // binary rows / the decompressed payload
  std::vector<std::size_t> column_base_;  // binary_compressed: where each field's column starts
  char* ascii_buffer_ = nullptr;          // POSIX getline's reused line buffer
  std::size_t ascii_buffer_size_ = 0;
  std::vector<double> ascii_values_;      // one parsed row
  bool ascii_checked_end_ = false;
};

}  // namespace fleetmap
