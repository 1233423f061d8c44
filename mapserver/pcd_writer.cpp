#include "mapserver/pcd_writer.hpp"

#include <cerrno>
#include <cstring>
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

}  // namespace

Result<std::unique_ptr<PcdWriter>> PcdWriter::create(const std::string& path, const PcdWriterSettings& settings) {
  std::unique_ptr<PcdWriter> w(new PcdWriter());
  w->settings_ = settings;
  w->path_ = path;
  w->partial_path_ = path + ".partial";
  w->file_ = std::fopen(w->partial_path_.c_str(), "wb");
  if (w->file_ == nullptr) {
    return InvalidArgument("cannot create '" + w->partial_path_ + "': " + std::strerror(errno));
  }
  const char* t = settings.double_xyz ? "8" : "4";
  std::string head = "# .PCD v0.7 - Point Cloud Data file format\n";
  for (const std::string& c : settings.comments) head += "# " + c + "\n";
  head += "VERSION 0.7\n";
  head += settings.with_intensity ? "FIELDS x y z intensity\n" : "FIELDS x y z\n";
  head += std::string("SIZE ") + t + " " + t + " " + t + (settings.with_intensity ? " 4\n" : "\n");
  head += settings.with_intensity ? "TYPE F F F F\nCOUNT 1 1 1 1\n" : "TYPE F F F\nCOUNT 1 1 1\n";
  if (std::fputs(head.c_str(), w->file_) < 0) return Internal("cannot write '" + w->partial_path_ + "'");
  w->width_pos_ = std::ftell(w->file_) + 6;  // after "WIDTH "
  std::string rest = "WIDTH " + padded_count(0) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n";
  if (std::fputs(rest.c_str(), w->file_) < 0) return Internal("cannot write '" + w->partial_path_ + "'");
  w->points_pos_ = std::ftell(w->file_) + 7;  // after "POINTS "
  rest = "POINTS " + padded_count(0) + "\nDATA binary\n";
  if (std::fputs(rest.c_str(), w->file_) < 0) return Internal("cannot write '" + w->partial_path_ + "'");
  w->bytes_ = static_cast<std::uint64_t>(std::ftell(w->file_));
  w->row_bytes_ = (settings.double_xyz ? 24 : 12) + (settings.with_intensity ? 4 : 0);
  w->buffer_.resize(std::max(settings.buffer_bytes / w->row_bytes_, std::size_t{1}) * w->row_bytes_);
  return w;
}

PcdWriter::~PcdWriter() {
  if (file_ != nullptr) std::fclose(file_);
  if (!finished_ && !partial_path_.empty()) std::remove(partial_path_.c_str());
}

Status PcdWriter::flush_buffer() {
  if (used_ == 0) return Status::Ok();
  if (std::fwrite(buffer_.data(), 1, used_, file_) != used_) {
    return Internal("write to '" + partial_path_ + "' failed: " + std::strerror(errno));
  }
  bytes_ += used_;
  used_ = 0;
  return Status::Ok();
}

Status PcdWriter::write(const SourcePoint* points, std::size_t n) {
  if (finished_ || file_ == nullptr) return FailedPrecondition("PcdWriter: write after finish");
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
    if (settings_.with_intensity) std::memcpy(p, &s.intensity, 4);
    used_ += row_bytes_;
  }
  points_ += n;
  return Status::Ok();
}

Status PcdWriter::finish() {
  if (finished_ || file_ == nullptr) return FailedPrecondition("PcdWriter: finish called twice");
  FLEETMAP_RETURN_IF_ERROR(flush_buffer());
  const std::string count = padded_count(points_);
  for (long pos : {width_pos_, points_pos_}) {
    if (std::fseek(file_, pos, SEEK_SET) != 0 || std::fwrite(count.data(), 1, count.size(), file_) != count.size()) {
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

}  // namespace fleetmap
