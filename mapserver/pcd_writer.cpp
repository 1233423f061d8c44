#include "mapserver/pcd_writer.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <limits>
#include <string>

namespace fleetmap {

namespace {

// Room for any 64-bit count; the padding is spaces before the newline.
constexpr int kCountWidth = 20;

std::string padded_count(std::uint64_t n) {
  std::string s = std::to_string(n);
  s.resize(kCountWidth, ' ');
  return s;
}

bool valid_type_size(char type, std::uint32_t size) {
  if (type == 'F') return size == 4 || size == 8;
  if (type == 'U' || type == 'I') return size == 1 || size == 2 || size == 4 || size == 8;
  return false;
}

bool single_line(const std::string& s) { return s.find_first_of("\r\n") == std::string::npos; }

// All fields of a row, in order: x y z [intensity] extras.
std::vector<PcdExtraField> row_fields(const PcdWriterSettings& s) {
  const std::uint32_t xyz_size = s.double_xyz ? 8 : 4;
  std::vector<PcdExtraField> fields = {{"x", 'F', xyz_size}, {"y", 'F', xyz_size}, {"z", 'F', xyz_size}};
  if (s.with_intensity) fields.push_back({"intensity", 'F', 4});
  fields.insert(fields.end(), s.extra_fields.begin(), s.extra_fields.end());
  return fields;
}

Status check_settings(const PcdWriterSettings& s) {
  const std::vector<PcdExtraField> fields = row_fields(s);
  for (std::size_t i = 0; i < fields.size(); ++i) {
    const PcdExtraField& f = fields[i];
    if (f.name.empty() || f.name.find_first_of(" \t\r\n") != std::string::npos) {
      return InvalidArgument("PcdWriter: field name '" + f.name + "' is empty or has whitespace");
    }
    if (!valid_type_size(f.type, f.size)) {
      return InvalidArgument("PcdWriter: field '" + f.name + "' has unsupported TYPE " + std::string(1, f.type) +
                             " SIZE " + std::to_string(f.size));
    }
    for (std::size_t j = 0; j < i; ++j) {
      if (fields[j].name == f.name) return InvalidArgument("PcdWriter: field '" + f.name + "' is listed twice");
    }
  }
  for (const std::string& c : s.comments) {
    if (!single_line(c)) return InvalidArgument("PcdWriter: a comment has a line break");
  }
  if (s.viewpoint.empty() || !single_line(s.viewpoint)) return InvalidArgument("PcdWriter: bad VIEWPOINT");
  return Status::Ok();
}

// The header with count placeholders; sets the placeholders' byte offsets.
std::string header_text(const PcdWriterSettings& s, std::size_t* width_pos, std::size_t* points_pos) {
  const std::vector<PcdExtraField> fields = row_fields(s);
  std::string head = "# .PCD v0.7 - Point Cloud Data file format\n";
  for (const std::string& c : s.comments) head += "# " + c + "\n";
  head += "VERSION 0.7\nFIELDS";
  for (const PcdExtraField& f : fields) head += " " + f.name;
  head += "\nSIZE";
  for (const PcdExtraField& f : fields) head += " " + std::to_string(f.size);
  head += "\nTYPE";
  for (const PcdExtraField& f : fields) head += std::string(" ") + f.type;
  head += "\nCOUNT";
  for (std::size_t i = 0; i < fields.size(); ++i) head += " 1";
  head += "\nWIDTH ";
  *width_pos = head.size();
  head += padded_count(0) + "\nHEIGHT 1\nVIEWPOINT " + s.viewpoint + "\nPOINTS ";
  *points_pos = head.size();
  head += padded_count(0) + "\nDATA binary\n";
  return head;
}

// double -> integer with NaN as 0 and out-of-range values clamped (a plain
// cast would be undefined behaviour there).
template <typename T>
T to_integer(double v) {
  if (!(v == v)) return T{0};
  const double lo = static_cast<double>(std::numeric_limits<T>::lowest());
  const double hi = static_cast<double>(std::numeric_limits<T>::max());
  if (v <= lo) return std::numeric_limits<T>::lowest();
  if (v >= hi) return std::numeric_limits<T>::max();
  return static_cast<T>(v);
}

// Writes `v` as one element of (type, size) at `p`, host (little-endian) order like the rest of the row.
void encode_value(double v, const PcdExtraField& f, std::uint8_t* p) {
  auto put = [p](auto value) { std::memcpy(p, &value, sizeof(value)); };
  switch (f.type) {
    case 'F':
      if (f.size == 8) put(v); else put(static_cast<float>(v));
      return;
    case 'U':
      if (f.size == 1) put(to_integer<std::uint8_t>(v));
      else if (f.size == 2) put(to_integer<std::uint16_t>(v));
      else if (f.size == 4) put(to_integer<std::uint32_t>(v));
      else put(to_integer<std::uint64_t>(v));
      return;
    default:
      if (f.size == 1) put(to_integer<std::int8_t>(v));
      else if (f.size == 2) put(to_integer<std::int16_t>(v));
      else if (f.size == 4) put(to_integer<std::int32_t>(v));
      else put(to_integer<std::int64_t>(v));
      return;
  }
}

}  // namespace

Status PcdWriter::init(const PcdWriterSettings& settings) {
  FLEETMAP_RETURN_IF_ERROR(check_settings(settings));
  settings_ = settings;
  row_bytes_ = 0;
  for (const PcdExtraField& f : row_fields(settings)) row_bytes_ += f.size;
  buffer_.resize(std::max(settings.buffer_bytes / row_bytes_, std::size_t{1}) * row_bytes_);
  return Status::Ok();
}

Result<std::unique_ptr<PcdWriter>> PcdWriter::create(const std::string& path, const PcdWriterSettings& settings) {
  std::unique_ptr<PcdWriter> w(new PcdWriter());
  FLEETMAP_RETURN_IF_ERROR(w->init(settings));
  w->path_ = path;
  w->partial_path_ = path + ".partial";
  w->file_ = std::fopen(w->partial_path_.c_str(), "wb");
  if (w->file_ == nullptr) {
    return InvalidArgument("cannot create '" + w->partial_path_ + "': " + std::strerror(errno));
  }
  const std::string head = header_text(settings, &w->width_pos_, &w->points_pos_);
  if (std::fwrite(head.data(), 1, head.size(), w->file_) != head.size()) {
    return Internal("cannot write '" + w->partial_path_ + "'");
  }
  w->bytes_ = head.size();
  return w;
}

Result<std::unique_ptr<PcdWriter>> PcdWriter::create_in_memory(const PcdWriterSettings& settings) {
  std::unique_ptr<PcdWriter> w(new PcdWriter());
  FLEETMAP_RETURN_IF_ERROR(w->init(settings));
  w->in_memory_ = true;
  w->memory_ = header_text(settings, &w->width_pos_, &w->points_pos_);
  w->memory_.reserve(w->memory_.size() + settings.reserve_points * w->row_bytes_);
  w->bytes_ = w->memory_.size();
  return w;
}

PcdWriter::~PcdWriter() {
  if (file_ != nullptr) std::fclose(file_);
  if (!finished_ && !partial_path_.empty()) std::remove(partial_path_.c_str());
}

Status PcdWriter::flush_buffer() {
  if (used_ == 0) return Status::Ok();
  if (in_memory_) {
    memory_.append(reinterpret_cast<const char*>(buffer_.data()), used_);
  } else if (std::fwrite(buffer_.data(), 1, used_, file_) != used_) {
    return Internal("write to '" + partial_path_ + "' failed: " + std::strerror(errno));
  }
  bytes_ += used_;
  used_ = 0;
  return Status::Ok();
}

Status PcdWriter::write(const SourcePoint* points, std::size_t n) {
  if (!settings_.extra_fields.empty()) {
    return FailedPrecondition("PcdWriter: the settings list extra fields; pass their values");
  }
  return write_rows(points, nullptr, n);
}

Status PcdWriter::write(const SourcePoint* points, const double* extra_values, std::size_t n) {
  if (!settings_.extra_fields.empty() && extra_values == nullptr && n > 0) {
    return InvalidArgument("PcdWriter: extra field values missing");
  }
  return write_rows(points, extra_values, n);
}

Status PcdWriter::write_rows(const SourcePoint* points, const double* extra_values, std::size_t n) {
  if (finished_ || (!in_memory_ && file_ == nullptr)) return FailedPrecondition("PcdWriter: write after finish");
  const std::size_t extras = settings_.extra_fields.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (used_ + row_bytes_ > buffer_.size()) FLEETMAP_RETURN_IF_ERROR(flush_buffer());
    std::uint8_t* p = buffer_.data() + used_;
    const SourcePoint& s = points[i];
    if (settings_.double_xyz) {
      std::memcpy(p, &s.x, 8);
      std::memcpy(p + 8, &s.y, 8);
      std::memcpy(p + 16, &s.z, 8);
      p += 24;
    } else {
      const float xyz[3] = {static_cast<float>(s.x), static_cast<float>(s.y), static_cast<float>(s.z)};
      std::memcpy(p, xyz, 12);
      p += 12;
    }
    if (settings_.with_intensity) {
      std::memcpy(p, &s.intensity, 4);
      p += 4;
    }
    for (std::size_t e = 0; e < extras; ++e) {
      const PcdExtraField& f = settings_.extra_fields[e];
      encode_value(extra_values[i * extras + e], f, p);
      p += f.size;
    }
    used_ += row_bytes_;
  }
  points_ += n;
  return Status::Ok();
}

Status PcdWriter::finish() {
  if (finished_ || (!in_memory_ && file_ == nullptr)) return FailedPrecondition("PcdWriter: finish called twice");
  FLEETMAP_RETURN_IF_ERROR(flush_buffer());
  const std::string count = padded_count(points_);
  if (in_memory_) {
    // The body is in memory anyway, so the placeholders become the exact
    // counts (one move of the body): a clean header for HTTP clients. POINTS
    // comes after WIDTH, so it is replaced first to keep width_pos_ valid.
    const std::string exact = std::to_string(points_);
    memory_.replace(points_pos_, count.size(), exact);
    memory_.replace(width_pos_, count.size(), exact);
    bytes_ = memory_.size();
    finished_ = true;
    return Status::Ok();
  }
  for (std::size_t pos : {width_pos_, points_pos_}) {
    if (std::fseek(file_, static_cast<long>(pos), SEEK_SET) != 0 ||
        std::fwrite(count.data(), 1, count.size(), file_) != count.size()) {
      return Internal("cannot rewrite the PCD header of '" + partial_path_ + "'");
    }
  }
  const int closed = std::fclose(file_);
  file_ = nullptr;
  if (closed != 0) return Internal("closing '" + partial_path_ + "' failed: " + std::strerror(errno));
  if (std::rename(partial_path_.c_str(), path_.c_str()) != 0) {
    return Internal("cannot rename '" + partial_path_ + "' to '" + path_ + "': " + std::strerror(errno));
  }
  finished_ = true;
  return Status::Ok();
}

std::string PcdWriter::release_bytes() {
  if (!in_memory_ || !finished_) return std::string();
  return std::move(memory_);
}

}  // namespace fleetmap
