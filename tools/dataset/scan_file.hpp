// scans.bin + scans.idx: the lidar sweeps of a dataset, one record each
// (tools/dataset/scan_codec.hpp), with an index of offsets so that reading
// scan i costs one seek (layout in docs/dataset-format.md).
//
// Thread safety: a writer is used by one thread. A reader's read() may be
// called from several threads at once (it uses pread on a shared descriptor).
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

#include "localizer/sensor_data.hpp"
#include "storage/status.hpp"
#include "tools/dataset/scan_codec.hpp"

namespace fleetmap::dataset {

inline constexpr std::size_t kScanIndexHeaderBytes = 24;
inline constexpr std::size_t kScanIndexEntryBytes = 24;

struct ScanIndexEntry {
  std::uint64_t offset = 0;  // of the record in scans.bin
  std::uint32_t bytes = 0;   // record size
  std::uint32_t point_count = 0;
  double stamp_s = 0.0;
};

class ScanFileWriter {
 public:
  // Creates (truncates) `bin_path` and remembers `index_path`, written by finish().
  static Result<ScanFileWriter> create(const std::string& bin_path, const std::string& index_path,
                                       const ScanQuantization& quantization, const ScanEncodeOptions& options);
  ScanFileWriter(ScanFileWriter&& other) noexcept;
  ScanFileWriter& operator=(ScanFileWriter&& other) noexcept;
  ScanFileWriter(const ScanFileWriter&) = delete;
  ScanFileWriter& operator=(const ScanFileWriter&) = delete;
  ~ScanFileWriter();

  const ScanQuantization& quantization() const { return quantization_; }
  const ScanEncodeOptions& options() const { return options_; }
  std::uint32_t next_index() const { return static_cast<std::uint32_t>(index_.size()); }

  // Encodes and appends. Stamps must not decrease.
  Status append(const LidarScan& scan);
  // Appends a record made by encode_scan_record(..., next_index(), ...) elsewhere
  // (lets callers encode in parallel and write in order).
  Status append_encoded(const std::string& record);
  // Writes the index and closes both files. Nothing may be appended after.
  Status finish();

  std::uint64_t bytes_written() const { return offset_; }
  std::uint64_t points_written() const { return points_; }

 private:
  ScanFileWriter() = default;
  std::FILE* file_ = nullptr;
  std::string bin_path_;
  std::string index_path_;
  ScanQuantization quantization_;
  ScanEncodeOptions options_;
  std::vector<ScanIndexEntry> index_;
  std::uint64_t offset_ = 0;
  std::uint64_t points_ = 0;
};

class ScanFileReader {
 public:
  // Opens and validates the file header and the whole index against the
  // file's size: a truncated scans.bin, an index that points past its end,
  // decreasing stamps or overlapping records are errors naming the file.
  static Result<ScanFileReader> open(const std::string& bin_path, const std::string& index_path);
  ScanFileReader(ScanFileReader&& other) noexcept;
  ScanFileReader& operator=(ScanFileReader&& other) noexcept;
  ScanFileReader(const ScanFileReader&) = delete;
  ScanFileReader& operator=(const ScanFileReader&) = delete;
  ~ScanFileReader();

  std::size_t size() const { return index_.size(); }
  const std::vector<ScanIndexEntry>& index() const { return index_; }
  const ScanQuantization& quantization() const { return quantization_; }
  std::uint64_t file_bytes() const { return file_bytes_; }

  // Reads and decodes scan i (O(1): one pread). `scratch` holds the record bytes
  // between calls so that a replay loop does not reallocate.
  Status read(std::size_t i, LidarScan* out, std::string* scratch) const;
  Result<LidarScan> read(std::size_t i) const;
  // First scan with stamp >= t (size() when none).
  std::size_t lower_bound(double stamp_s) const;

 private:
  ScanFileReader() = default;
  int fd_ = -1;
  std::string bin_path_;
  std::vector<ScanIndexEntry> index_;
  ScanQuantization quantization_;
  std::uint64_t file_bytes_ = 0;
};

}  // namespace fleetmap::dataset
