#include "tools/dataset/scan_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <fstream>
#include <utility>

#include "tools/dataset/internal/le_bytes.hpp"
#include "tools/dataset/internal/read_file.hpp"

namespace fleetmap::dataset {

namespace {

using namespace internal;

constexpr char kBinMagic[8] = {'F', 'M', 'S', 'C', 'A', 'N', 'S', '1'};
constexpr char kIndexMagic[8] = {'F', 'M', 'S', 'C', 'I', 'D', 'X', '1'};
constexpr std::uint32_t kFileVersion = 1;

std::string file_header(const ScanQuantization& q) {
  std::string h(kBinMagic, 8);
  put_u32(h, kFileVersion);
  put_u32(h, static_cast<std::uint32_t>(q.ring_elevations_deg.size()));
  put_f64(h, q.range_step_m);
  put_f64(h, q.elevation_step_deg);
  for (double e : q.ring_elevations_deg) put_f64(h, e);
  return h;
}

std::string errno_text() { return std::strerror(errno); }

// pread until `n` bytes are in or the file ends.
bool pread_all(int fd, char* dst, std::size_t n, std::uint64_t offset) {
  while (n > 0) {
    const ssize_t got = ::pread(fd, dst, n, static_cast<off_t>(offset));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) return false;
    dst += got;
    n -= static_cast<std::size_t>(got);
    offset += static_cast<std::uint64_t>(got);
  }
  return true;
}

}  // namespace

// ---------------------------------------------------------------- writer

Result<ScanFileWriter> ScanFileWriter::create(const std::string& bin_path, const std::string& index_path,
                                              const ScanQuantization& quantization,
                                              const ScanEncodeOptions& options) {
  if (quantization.ring_elevations_deg.empty() || quantization.ring_elevations_deg.size() > 255) {
    return InvalidArgument("scan file: ring table must hold 1..255 rings");
  }
  ScanFileWriter w;
  w.file_ = std::fopen(bin_path.c_str(), "wb");
  if (w.file_ == nullptr) return Unavailable("cannot create " + bin_path + ": " + errno_text());
  w.bin_path_ = bin_path;
  w.index_path_ = index_path;
  w.quantization_ = quantization;
  w.options_ = options;
  const std::string header = file_header(quantization);
  if (std::fwrite(header.data(), 1, header.size(), w.file_) != header.size()) {
    return Unavailable("cannot write " + bin_path + ": " + errno_text());
  }
  w.offset_ = header.size();
  return w;
}

ScanFileWriter::ScanFileWriter(ScanFileWriter&& o) noexcept { *this = std::move(o); }

ScanFileWriter& ScanFileWriter::operator=(ScanFileWriter&& o) noexcept {
  if (this != &o) {
    if (file_ != nullptr) std::fclose(file_);
    file_ = std::exchange(o.file_, nullptr);
    bin_path_ = std::move(o.bin_path_);
    index_path_ = std::move(o.index_path_);
    quantization_ = std::move(o.quantization_);
    options_ = o.options_;
    index_ = std::move(o.index_);
    offset_ = o.offset_;
    points_ = o.points_;
  }
  return *this;
}

ScanFileWriter::~ScanFileWriter() {
  if (file_ != nullptr) std::fclose(file_);
}

Status ScanFileWriter::append(const LidarScan& scan) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::string record,
                            encode_scan_record(scan, next_index(), quantization_, options_));
  return append_encoded(record);
}

Status ScanFileWriter::append_encoded(const std::string& record) {
  if (file_ == nullptr) return FailedPrecondition(bin_path_ + ": writer is finished");
  FLEETMAP_ASSIGN_OR_RETURN(const ScanRecordHeader header, peek_scan_record(record));
  if (header.scan_index != next_index()) {
    return InvalidArgument(bin_path_ + ": record " + std::to_string(header.scan_index) + " appended at position " +
                           std::to_string(next_index()));
  }
  if (header.stored_bytes != record.size()) return InvalidArgument(bin_path_ + ": malformed record");
  if (!index_.empty() && header.stamp_s < index_.back().stamp_s) {
    return InvalidArgument(bin_path_ + ": scan " + std::to_string(header.scan_index) + " stamp " +
                           std::to_string(header.stamp_s) + " s is before the previous scan's");
  }
  if (std::fwrite(record.data(), 1, record.size(), file_) != record.size()) {
    return Unavailable("cannot write " + bin_path_ + ": " + errno_text());
  }
  index_.push_back({offset_, header.stored_bytes, header.point_count, header.stamp_s});
  offset_ += record.size();
  points_ += header.point_count;
  return Status::Ok();
}

Status ScanFileWriter::finish() {
  if (file_ == nullptr) return FailedPrecondition(bin_path_ + ": writer is already finished");
  const bool closed = std::fclose(file_) == 0;
  file_ = nullptr;
  if (!closed) return Unavailable("cannot close " + bin_path_ + ": " + errno_text());
  std::string idx(kIndexMagic, 8);
  put_u32(idx, kFileVersion);
  put_u32(idx, 0);
  put_u64(idx, index_.size());
  for (const ScanIndexEntry& e : index_) {
    put_u64(idx, e.offset);
    put_u32(idx, e.bytes);
    put_u32(idx, e.point_count);
    put_f64(idx, e.stamp_s);
  }
  std::ofstream out(index_path_, std::ios::binary | std::ios::trunc);
  out.write(idx.data(), static_cast<std::streamsize>(idx.size()));
  out.close();
  if (!out) return Unavailable("cannot write " + index_path_);
  return Status::Ok();
}

// ---------------------------------------------------------------- reader

Result<ScanFileReader> ScanFileReader::open(const std::string& bin_path, const std::string& index_path) {
  ScanFileReader r;
  r.bin_path_ = bin_path;
  r.fd_ = ::open(bin_path.c_str(), O_RDONLY | O_CLOEXEC);
  if (r.fd_ < 0) return NotFound("cannot open " + bin_path + ": " + errno_text());
  struct stat st {};
  if (::fstat(r.fd_, &st) != 0) return Unavailable("cannot stat " + bin_path + ": " + errno_text());
  r.file_bytes_ = static_cast<std::uint64_t>(st.st_size);

  char fixed[32];
  if (r.file_bytes_ < sizeof fixed || !pread_all(r.fd_, fixed, sizeof fixed, 0)) {
    return DataLoss(bin_path + ": truncated file header");
  }
  if (std::memcmp(fixed, kBinMagic, 8) != 0) return DataLoss(bin_path + ": not a fleetmap scans file (bad magic)");
  if (get_u32(fixed + 8) != kFileVersion) {
    return DataLoss(bin_path + ": unsupported scans file version " + std::to_string(get_u32(fixed + 8)));
  }
  const std::uint32_t rings = get_u32(fixed + 12);
  if (rings == 0 || rings > 255) return DataLoss(bin_path + ": ring count " + std::to_string(rings) + " out of range");
  r.quantization_.range_step_m = get_f64(fixed + 16);
  r.quantization_.elevation_step_deg = get_f64(fixed + 24);
  if (!(r.quantization_.range_step_m > 0.0) || !(r.quantization_.elevation_step_deg > 0.0)) {
    return DataLoss(bin_path + ": bad quantization steps");
  }
  const std::uint64_t header_bytes = sizeof fixed + 8ull * rings;
  std::string elevations(8ull * rings, '\0');
  if (r.file_bytes_ < header_bytes || !pread_all(r.fd_, elevations.data(), elevations.size(), sizeof fixed)) {
    return DataLoss(bin_path + ": truncated ring table");
  }
  for (std::uint32_t i = 0; i < rings; ++i) r.quantization_.ring_elevations_deg.push_back(get_f64(&elevations[8 * i]));

  FLEETMAP_ASSIGN_OR_RETURN(const std::string idx, read_whole_file(index_path));
  if (idx.size() < kScanIndexHeaderBytes || std::memcmp(idx.data(), kIndexMagic, 8) != 0) {
    return DataLoss(index_path + ": not a fleetmap scan index (bad magic or truncated header)");
  }
  const std::uint64_t count = get_u64(idx.data() + 16);
  if (idx.size() != kScanIndexHeaderBytes + count * kScanIndexEntryBytes) {
    return DataLoss(index_path + ": holds " + std::to_string(idx.size()) + " bytes, expected " +
                    std::to_string(kScanIndexHeaderBytes + count * kScanIndexEntryBytes) + " for " +
                    std::to_string(count) + " scans (truncated?)");
  }
  r.index_.resize(count);
  std::uint64_t expected_offset = header_bytes;
  for (std::uint64_t i = 0; i < count; ++i) {
    const char* p = idx.data() + kScanIndexHeaderBytes + i * kScanIndexEntryBytes;
    ScanIndexEntry& e = r.index_[i];
    e.offset = get_u64(p);
    e.bytes = get_u32(p + 8);
    e.point_count = get_u32(p + 12);
    e.stamp_s = get_f64(p + 16);
    const std::string where = index_path + ": entry " + std::to_string(i) + ": ";
    if (e.offset != expected_offset) return DataLoss(where + "offset does not follow the previous record");
    if (!std::isfinite(e.stamp_s)) return DataLoss(where + "stamp is not finite");
    if (i > 0 && e.stamp_s < r.index_[i - 1].stamp_s) return DataLoss(where + "stamps are not in time order");
    if (e.bytes < kScanRecordHeaderBytes + 4ull * rings) return DataLoss(where + "record size too small");
    expected_offset += e.bytes;
    if (expected_offset > r.file_bytes_) {
      return DataLoss(bin_path + ": truncated: scan " + std::to_string(i) + " ends at byte " +
                      std::to_string(expected_offset) + " but the file has " + std::to_string(r.file_bytes_));
    }
  }
  if (expected_offset != r.file_bytes_) {
    return DataLoss(bin_path + ": " + std::to_string(r.file_bytes_ - expected_offset) +
                    " bytes after the last indexed scan (index out of date?)");
  }
  return r;
}

ScanFileReader::ScanFileReader(ScanFileReader&& o) noexcept { *this = std::move(o); }

ScanFileReader& ScanFileReader::operator=(ScanFileReader&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = std::exchange(o.fd_, -1);
    bin_path_ = std::move(o.bin_path_);
    index_ = std::move(o.index_);
    quantization_ = std::move(o.quantization_);
    file_bytes_ = o.file_bytes_;
  }
  return *this;
}

ScanFileReader::~ScanFileReader() {
  if (fd_ >= 0) ::close(fd_);
}

Status ScanFileReader::read(std::size_t i, LidarScan* out, std::string* scratch) const {
  if (i >= index_.size()) {
    return OutOfRange(bin_path_ + ": scan " + std::to_string(i) + " of " + std::to_string(index_.size()));
  }
  const ScanIndexEntry& e = index_[i];
  scratch->resize(e.bytes);
  if (!pread_all(fd_, scratch->data(), e.bytes, e.offset)) {
    return DataLoss(bin_path_ + ": cannot read scan " + std::to_string(i) + " (truncated?)");
  }
  const std::string where = bin_path_ + ": ";
  auto header = peek_scan_record(*scratch);
  if (!header.ok()) return header.status().with_context(bin_path_ + ": scan " + std::to_string(i));
  if (header->scan_index != i || header->stamp_s != e.stamp_s || header->point_count != e.point_count) {
    return DataLoss(where + "scan " + std::to_string(i) + "'s record does not match its index entry");
  }
  Status s = decode_scan_record(*scratch, quantization_, out);
  if (!s.ok()) return s.with_context(bin_path_);
  return Status::Ok();
}

Result<LidarScan> ScanFileReader::read(std::size_t i) const {
  LidarScan scan;
  std::string scratch;
  FLEETMAP_RETURN_IF_ERROR(read(i, &scan, &scratch));
  return scan;
}

std::size_t ScanFileReader::lower_bound(double stamp_s) const {
  auto it = std::lower_bound(index_.begin(), index_.end(), stamp_s,
                             [](const ScanIndexEntry& e, double t) { return e.stamp_s < t; });
  return static_cast<std::size_t>(it - index_.begin());
}

}  // namespace fleetmap::dataset
