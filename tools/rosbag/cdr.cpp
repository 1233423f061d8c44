#include "tools/rosbag/cdr.hpp"

#include <cstring>

namespace fleetmap::rosbag {

namespace {
constexpr std::size_t kEncapsulationBytes = 4;

std::uint64_t load_le(const char* p, std::size_t n) {
  std::uint64_t v = 0;
  for (std::size_t i = n; i-- > 0;) v = (v << 8) | static_cast<unsigned char>(p[i]);
  return v;
}
}  // namespace

CdrReader::CdrReader(std::string_view bytes, WireFormat format) : bytes_(bytes), format_(format) {
  if (format_ == WireFormat::kRos1) return;
  if (bytes_.size() < kEncapsulationBytes) {
    fail("shorter than the 4-byte CDR encapsulation header");
    return;
  }
  if (bytes_[0] != 0x00 || (bytes_[1] != 0x01 && bytes_[1] != 0x00)) {
    fail("not a plain CDR encapsulation (header bytes " + std::to_string(static_cast<unsigned char>(bytes_[0])) + ", " +
         std::to_string(static_cast<unsigned char>(bytes_[1])) + ")");
    return;
  }
  if (bytes_[1] == 0x00) {
    fail("big-endian CDR is not supported");
    return;
  }
  pos_ = origin_ = kEncapsulationBytes;
}

void CdrReader::fail(const std::string& why) {
  if (status_.ok()) status_ = InvalidArgument("CDR at byte " + std::to_string(pos_) + ": " + why);
}

bool CdrReader::take(std::size_t n) {
  if (!status_.ok()) return false;
  const std::size_t rel = pos_ - origin_;
  const std::size_t aligned = format_ == WireFormat::kRos1 ? pos_ : pos_ + ((n - rel % n) % n);
  if (aligned > bytes_.size() || bytes_.size() - aligned < n) {
    fail("message ends early (needs " + std::to_string(n) + " more bytes)");
    return false;
  }
  pos_ = aligned;
  return true;
}

std::uint8_t CdrReader::u8() {
  if (!take(1)) return 0;
  return static_cast<std::uint8_t>(bytes_[pos_++]);
}
std::uint16_t CdrReader::u16() {
  if (!take(2)) return 0;
  const auto v = static_cast<std::uint16_t>(load_le(bytes_.data() + pos_, 2));
  pos_ += 2;
  return v;
}
std::uint32_t CdrReader::u32() {
  if (!take(4)) return 0;
  const auto v = static_cast<std::uint32_t>(load_le(bytes_.data() + pos_, 4));
  pos_ += 4;
  return v;
}
std::uint64_t CdrReader::u64() {
  if (!take(8)) return 0;
  const std::uint64_t v = load_le(bytes_.data() + pos_, 8);
  pos_ += 8;
  return v;
}
double CdrReader::f64() {
  const std::uint64_t bits = u64();
  double v;
  std::memcpy(&v, &bits, sizeof v);
  return v;
}
float CdrReader::f32() {
  const std::uint32_t bits = u32();
  float v;
  std::memcpy(&v, &bits, sizeof v);
  return v;
}

std::string CdrReader::string() {
  const std::uint32_t n = u32();
  if (!ok()) return {};
  if (n == 0) return {};  // some writers omit the NUL of an empty string
  if (n > remaining()) {
    fail("string of " + std::to_string(n) + " bytes exceeds the " + std::to_string(remaining()) + " left");
    return {};
  }
  std::string s(bytes_.data() + pos_, format_ == WireFormat::kRos1 ? n : n - 1);
  pos_ += n;
  return s;
}

std::uint32_t CdrReader::sequence_length(std::size_t min_element_bytes) {
  const std::uint32_t n = u32();
  if (!ok()) return 0;
  if (min_element_bytes > 0 && n > remaining() / min_element_bytes) {
    fail("sequence of " + std::to_string(n) + " elements exceeds the " + std::to_string(remaining()) + " bytes left");
    return 0;
  }
  return n;
}

std::string_view CdrReader::byte_sequence() {
  const std::uint32_t n = sequence_length(1);
  if (!ok()) return {};
  const std::string_view v = bytes_.substr(pos_, n);
  pos_ += n;
  return v;
}

CdrWriter::CdrWriter() { out_.assign("\x00\x01\x00\x00", kEncapsulationBytes); }

void CdrWriter::align(std::size_t n) {
  const std::size_t rel = out_.size() - kEncapsulationBytes;
  out_.append((n - rel % n) % n, '\0');
}
void CdrWriter::u8(std::uint8_t v) { out_.push_back(static_cast<char>(v)); }
void CdrWriter::u16(std::uint16_t v) {
  align(2);
  for (int i = 0; i < 2; ++i) out_.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
void CdrWriter::u32(std::uint32_t v) {
  align(4);
  for (int i = 0; i < 4; ++i) out_.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
void CdrWriter::u64(std::uint64_t v) {
  align(8);
  for (int i = 0; i < 8; ++i) out_.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
void CdrWriter::f64(double v) {
  std::uint64_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  u64(bits);
}
void CdrWriter::f32(float v) {
  std::uint32_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  u32(bits);
}
void CdrWriter::string(std::string_view v) {
  u32(static_cast<std::uint32_t>(v.size() + 1));
  out_.append(v);
  out_.push_back('\0');
}
void CdrWriter::byte_sequence(std::string_view v) {
  u32(static_cast<std::uint32_t>(v.size()));
  out_.append(v);
}

}  // namespace fleetmap::rosbag
