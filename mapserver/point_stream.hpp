// PointStream: a survey file read as a sequence of points, chunk by chunk.
//
// Importers pull points through this interface so that a reader never has to
// hold a whole map: PCD (ascii / binary) streams with a fixed buffer; formats
// that cannot stream (PCD binary_compressed, PLY through PCL) hold one file's
// payload. Coordinates are double all the way, because survey files often
// carry UTM eastings/northings that float cannot hold to the millimetre.
//
// Non-finite values are passed through unchanged: what to do with a NaN
// point is the importer's policy, not the reader's.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "storage/status.hpp"

namespace fleetmap {

struct SourcePoint {
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
  float intensity = 0.0f;  // 0 when the file has no intensity field
};

struct PointStreamInfo {
  std::string path;
  std::string format;              // "pcd ascii", "pcd binary", "pcd binary_compressed", "ply"
  std::uint64_t declared_points = 0;  // as the file's header states it
  bool has_intensity = false;
  bool double_xyz = false;         // x/y/z are stored as 64-bit values in the file
  std::uint64_t file_bytes = 0;
};

class PointStream {
 public:
  virtual ~PointStream() = default;
  virtual const PointStreamInfo& info() const = 0;
  // Fills up to `capacity` points; returns how many (0 only at the end).
  // A file that ends before `declared_points`, or holds more, is an error.
  virtual Result<std::size_t> read(SourcePoint* out, std::size_t capacity) = 0;
  // Bytes of the file consumed so far (for progress).
  virtual std::uint64_t bytes_consumed() const = 0;
};

}  // namespace fleetmap
