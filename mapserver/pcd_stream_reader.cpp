#include "mapserver/pcd_stream_reader.hpp"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>

#include <sys/stat.h>

#include "mapserver/lzf.hpp"

namespace fleetmap {

namespace {

std::string errno_text() { return std::strerror(errno); }

}  // namespace

PcdStreamReader::~PcdStreamReader() {
  if (file_ != nullptr) std::fclose(file_);
  std::free(ascii_buffer_);
}

Result<std::unique_ptr<PcdStreamReader>> PcdStreamReader::open(const std::string& path, const Settings& settings) {
  std::unique_ptr<PcdStreamReader> r(new PcdStreamReader());
  r->settings_ = settings;
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return NotFound("cannot open '" + path + "': " + errno_text());
  if (!S_ISREG(st.st_mode)) return InvalidArgument("'" + path + "' is not a regular file");
  r->file_ = std::fopen(path.c_str(), "rb");
  if (r->file_ == nullptr) return NotFound("cannot open '" + path + "': " + errno_text());
  const std::uint64_t file_bytes = static_cast<std::uint64_t>(st.st_size);

  auto header = read_pcd_header(r->file_);
  if (!header.ok()) return header.status().with_context(path);
  r->header_ = std::move(header).value();
  const PcdHeader& h = r->header_;

  auto field_ref = [&](const char* name, bool required) -> Result<std::optional<FieldRef>> {
    const auto index = h.find_field(name);
    if (!index) {
      if (required) return InvalidArgument(path + ": PCD has no '" + name + "' field (need x, y, z)");
      return std::optional<FieldRef>();
    }
    const PcdField& f = h.fields[*index];
    if (required && f.count != 1) {
      return InvalidArgument(path + ": field '" + std::string(name) + "' has COUNT " + std::to_string(f.count) +
                             ", expected 1");
    }
    FieldRef ref;
    ref.offset = f.offset;
    ref.type = f.type;
    ref.size = f.size;
    std::size_t column = 0;
    for (std::size_t i = 0; i < *index; ++i) column += h.fields[i].count;
    ref.column = column;
    return std::optional<FieldRef>(ref);
  };
  FLEETMAP_ASSIGN_OR_RETURN(auto x, field_ref("x", true));
  FLEETMAP_ASSIGN_OR_RETURN(auto y, field_ref("y", true));
  FLEETMAP_ASSIGN_OR_RETURN(auto z, field_ref("z", true));
  FLEETMAP_ASSIGN_OR_RETURN(r->intensity_, field_ref("intensity", false));
  r->x_ = *x;
  r->y_ = *y;
  r->z_ = *z;
  for (const PcdField& f : h.fields) r->ascii_tokens_per_row_ += f.count;

  r->info_.path = path;
  r->info_.format = std::string("pcd ") + to_string(h.data);
  r->info_.declared_points = h.points;
  r->info_.has_intensity = r->intensity_.has_value();
  r->info_.double_xyz = r->x_.size == 8 && r->y_.size == 8;
  r->info_.file_bytes = file_bytes;
  r->bytes_consumed_ = h.data_offset;

  const std::uint64_t data_bytes = file_bytes - h.data_offset;
  if (h.data == PcdDataFormat::kBinary) {
    // The size is known up front: a short or long file is refused before a
    // single point is handed out.
    if (h.row_bytes != 0 && h.points > UINT64_MAX / h.row_bytes) return InvalidArgument(path + ": POINTS too large");
    const std::uint64_t expected = h.points * h.row_bytes;
    if (data_bytes < expected) {
      return DataLoss(path + ": truncated binary PCD: header declares " + std::to_string(h.points) + " points (" +
                      std::to_string(expected) + " bytes) but the file holds " + std::to_string(data_bytes) +
                      " data bytes (" + std::to_string(data_bytes / h.row_bytes) + " points)");
    }
    if (data_bytes > expected) {
      return InvalidArgument(path + ": binary PCD holds " + std::to_string(data_bytes - expected) +
                             " bytes after the " + std::to_string(h.points) + " points its header declares");
    }
    const std::size_t rows = std::max<std::size_t>(1, settings.buffer_bytes / std::max<std::size_t>(1, h.row_bytes));
    r->buffer_.resize(rows * h.row_bytes);
  } else if (h.data == PcdDataFormat::kBinaryCompressed) {
    FLEETMAP_RETURN_IF_ERROR(r->init_compressed().with_context(path));
  } else {
    // A row takes at least a digit and a newline: a count beyond that is
    // refused (as a truncated file, like binary) before anyone reserves for it.
    if (h.points > data_bytes / 2 + 1) {
      return DataLoss(path + ": truncated ascii PCD: header declares " + std::to_string(h.points) +
                      " points, more than its " + std::to_string(data_bytes) + " data bytes can hold");
    }
    r->ascii_values_.resize(r->ascii_tokens_per_row_);
  }
  return r;
}

Status PcdStreamReader::init_compressed() {
  const PcdHeader& h = header_;
  const std::uint64_t data_bytes = info_.file_bytes - h.data_offset;
  if (h.points == 0) return Status::Ok();
  std::uint32_t sizes[2] = {0, 0};
  if (data_bytes < sizeof sizes || std::fread(sizes, sizeof sizes, 1, file_) != 1) {
    return DataLoss("truncated binary_compressed PCD: no payload size words after the header");
  }
  const std::uint64_t compressed = sizes[0];
  const std::uint64_t uncompressed = sizes[1];
  if (h.row_bytes != 0 && h.points > UINT64_MAX / h.row_bytes) return InvalidArgument("POINTS too large");
  const std::uint64_t expected = h.points * h.row_bytes;
  if (uncompressed != expected) {
    return InvalidArgument("binary_compressed PCD: payload decompresses to " + std::to_string(uncompressed) +
                           " bytes but " + std::to_string(h.points) + " points of " + std::to_string(h.row_bytes) +
                           " bytes need " + std::to_string(expected));
  }
  if (compressed > data_bytes - sizeof sizes) {
    return DataLoss("truncated binary_compressed PCD: payload of " + std::to_string(compressed) +
                    " bytes, file holds " + std::to_string(data_bytes - sizeof sizes));
  }
  // An LZF back-reference of 3 bytes expands to at most 264 (lzf.hpp): a
  // larger ratio is a lying size word, refused before allocating for it.
  if (uncompressed > 88 * compressed + 8) {
    return InvalidArgument("binary_compressed PCD: " + std::to_string(compressed) + " compressed bytes cannot hold " +
                           std::to_string(uncompressed) + " bytes of LZF payload");
  }
  if (uncompressed > settings_.max_compressed_payload_bytes) {
    return ResourceExhausted("binary_compressed PCD payload of " + std::to_string(uncompressed) +
                             " bytes exceeds the limit; convert it to binary PCD to stream it");
  }
  std::vector<std::uint8_t> packed(compressed);
  if (compressed > 0 && std::fread(packed.data(), 1, compressed, file_) != compressed) {
    return DataLoss("binary_compressed PCD: read error in the payload");
  }
  buffer_.resize(uncompressed);
  FLEETMAP_RETURN_IF_ERROR(lzf_decompress(packed.data(), packed.size(), buffer_.data(), buffer_.size()));
  // Field-major layout: each field's values for all points, one after another.
  column_base_.resize(h.fields.size());
  std::size_t base = 0;
  for (std::size_t i = 0; i < h.fields.size(); ++i) {
    column_base_[i] = base;
    base += h.points * h.fields[i].bytes();
  }
  // Point the field refs at their columns (offset now = column base).
  auto rebase = [&](FieldRef& ref) {
    for (std::size_t i = 0; i < h.fields.size(); ++i) {
      if (h.fields[i].offset == ref.offset) {
        ref.offset = column_base_[i];
        ref.stride = h.fields[i].bytes();
        return;
      }
    }
  };
  rebase(x_);
  rebase(y_);
  rebase(z_);
  if (intensity_) rebase(*intensity_);
  bytes_consumed_ = info_.file_bytes;
  return Status::Ok();
}

Result<std::size_t> PcdStreamReader::read(SourcePoint* out, std::size_t capacity) {
  if (points_done_ >= header_.points || capacity == 0) {
    if (header_.data == PcdDataFormat::kAscii && points_done_ >= header_.points) {
      FLEETMAP_RETURN_IF_ERROR(check_no_trailing_ascii());
    }
    return std::size_t{0};
  }
  switch (header_.data) {
    case PcdDataFormat::kBinary: return read_binary(out, capacity);
    case PcdDataFormat::kAscii: return read_ascii(out, capacity);
    case PcdDataFormat::kBinaryCompressed: return read_compressed(out, capacity);
  }
  return Internal("unknown PCD data format");
}

Result<std::size_t> PcdStreamReader::read_binary(SourcePoint* out, std::size_t capacity) {
  const std::size_t row = header_.row_bytes;
  std::size_t want = std::min<std::uint64_t>(capacity, header_.points - points_done_);
  want = std::min(want, buffer_.size() / row);
  const std::size_t got = std::fread(buffer_.data(), row, want, file_);
  if (got != want) {
    return DataLoss(info_.path + ": truncated binary PCD: read failed after " +
                    std::to_string(points_done_ + got) + " of " + std::to_string(header_.points) + " points");
  }
  const std::uint8_t* p = buffer_.data();
  for (std::size_t i = 0; i < got; ++i, p += row) {
    SourcePoint& s = out[i];
    s.x = decode_pcd_value(p + x_.offset, x_.type, x_.size);
    s.y = decode_pcd_value(p + y_.offset, y_.type, y_.size);
    s.z = decode_pcd_value(p + z_.offset, z_.type, z_.size);
    s.intensity = intensity_ ? static_cast<float>(decode_pcd_value(p + intensity_->offset, intensity_->type,
                                                                   intensity_->size))
                             : 0.0f;
  }
  points_done_ += got;
  bytes_consumed_ += static_cast<std::uint64_t>(got) * row;
  return got;
}

Result<std::size_t> PcdStreamReader::read_compressed(SourcePoint* out, std::size_t capacity) {
  const std::size_t n = std::min<std::uint64_t>(capacity, header_.points - points_done_);
  const std::uint8_t* base = buffer_.data();
  auto value = [&](const FieldRef& f, std::uint64_t i) {
    return decode_pcd_value(base + f.offset + i * f.stride, f.type, f.size);
  };
  for (std::size_t k = 0; k < n; ++k) {
    const std::uint64_t i = points_done_ + k;
    out[k].x = value(x_, i);
    out[k].y = value(y_, i);
    out[k].z = value(z_, i);
    out[k].intensity = intensity_ ? static_cast<float>(value(*intensity_, i)) : 0.0f;
  }
  points_done_ += n;
  return n;
}

Result<std::size_t> PcdStreamReader::read_ascii(SourcePoint* out, std::size_t capacity) {
  const std::size_t n = std::min<std::uint64_t>(capacity, header_.points - points_done_);
  std::size_t filled = 0;
  while (filled < n) {
    errno = 0;
    const ssize_t len = ::getline(&ascii_buffer_, &ascii_buffer_size_, file_);
    if (len < 0) {
      return DataLoss(info_.path + ": truncated ascii PCD: header declares " + std::to_string(header_.points) +
                      " points, the file ends after " + std::to_string(points_done_ + filled));
    }
    ++ascii_line_;
    bytes_consumed_ += static_cast<std::uint64_t>(len);
    const char* p = ascii_buffer_;
    std::size_t tokens = 0;
    for (;;) {
      while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n') ++p;
      if (*p == '\0') break;
      char* end = nullptr;
      const double v = std::strtod(p, &end);
      if (end == p || (*end != '\0' && *end != ' ' && *end != '\t' && *end != '\r' && *end != '\n')) {
        return InvalidArgument(info_.path + ": ascii PCD data line " + std::to_string(ascii_line_) +
                               ": not a number");
      }
      if (tokens < ascii_values_.size()) ascii_values_[tokens] = v;
      ++tokens;
      p = end;
    }
    if (tokens == 0) continue;  // blank line
    if (tokens != ascii_tokens_per_row_) {
      return InvalidArgument(info_.path + ": ascii PCD data line " + std::to_string(ascii_line_) + " has " +
                             std::to_string(tokens) + " values, the header declares " +
                             std::to_string(ascii_tokens_per_row_));
    }
    SourcePoint& s = out[filled++];
    s.x = ascii_values_[x_.column];
    s.y = ascii_values_[y_.column];
    s.z = ascii_values_[z_.column];
    s.intensity = intensity_ ? static_cast<float>(ascii_values_[intensity_->column]) : 0.0f;
  }
  points_done_ += filled;
  if (points_done_ >= header_.points) FLEETMAP_RETURN_IF_ERROR(check_no_trailing_ascii());
  return filled;
}

Status PcdStreamReader::check_no_trailing_ascii() {
  if (ascii_checked_end_) return Status::Ok();
  ascii_checked_end_ = true;
  for (;;) {
    const ssize_t len = ::getline(&ascii_buffer_, &ascii_buffer_size_, file_);
    if (len < 0) return Status::Ok();
    ++ascii_line_;
    bytes_consumed_ += static_cast<std::uint64_t>(len);
    for (ssize_t i = 0; i < len; ++i) {
      const char c = ascii_buffer_[i];
      if (c != ' ' && c != '\t' && c != '\r' && c != '\n') {
        return InvalidArgument(info_.path + ": ascii PCD has data after the " + std::to_string(header_.points) +
                               " points its header declares (line " + std::to_string(ascii_line_) + ")");
      }
    }
  }
}

}  // namespace fleetmap
