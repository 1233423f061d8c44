// CDR, the wire format of ROS 2 messages: OMG DDS-XTypes 1.3 section 7.4
// ("XCDR version 1", plain CDR of CORBA 3.4 Part 2 section 9.3) as rmw
// implementations (Fast DDS, Cyclone DDS) serialize ROS 2 messages.
//
// A message starts with a 4-byte encapsulation header: {0x00, 0x01} is
// CDR little-endian, {0x00, 0x00} big-endian, then two option bytes. After
// it, every primitive of size n (1, 2, 4, 8) starts at an offset that is a
// multiple of n counted from the end of the header. A string is a u32
// length that counts its terminating NUL, then the bytes and the NUL; a
// sequence is a u32 element count, then the elements; a fixed array has no
// count. Only little-endian is accepted (every ROS 2 platform writes it).
//
// CdrReader checks every length against the bytes that remain: a bad
// message sets a sticky error naming the offset instead of reading past the
// end. CdrWriter produces the same layout (for tests and exporters).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "storage/status.hpp"

namespace fleetmap::rosbag {

// ROS 2's CDR, or ROS 1's serialization (roscpp_serialization: the same
// little-endian primitives and u32-prefixed sequences, but no encapsulation
// header, no alignment padding, strings without a NUL, and a u32 `seq` at
// the start of std_msgs/Header).
enum class WireFormat { kCdr, kRos1 };

class CdrReader {
 public:
  // `bytes` must outlive the reader; reads are views into it.
  explicit CdrReader(std::string_view bytes, WireFormat format = WireFormat::kCdr);
  WireFormat format() const { return format_; }

  std::uint8_t u8();
  std::int8_t i8() { return static_cast<std::int8_t>(u8()); }
  bool boolean() { return u8() != 0; }
  std::uint16_t u16();
  std::uint32_t u32();
  std::int32_t i32() { return static_cast<std::int32_t>(u32()); }
  std::uint64_t u64();
  double f64();
  float f32();
  std::string string();
  // A sequence's element count, refused when the remaining bytes cannot hold
  // `count * min_element_bytes`.
  std::uint32_t sequence_length(std::size_t min_element_bytes);
  // A uint8[] sequence as a view into the message.
  std::string_view byte_sequence();

  bool ok() const { return status_.ok(); }
  const Status& status() const { return status_; }
  std::size_t offset() const { return pos_; }
  std::size_t remaining() const { return pos_ <= bytes_.size() ? bytes_.size() - pos_ : 0; }
  void fail(const std::string& why);

 private:
  // Aligns to `n` (relative to the end of the encapsulation header) and
  // checks that `n` bytes remain; false (and the error set) otherwise.
  bool take(std::size_t n);

  std::string_view bytes_;
  WireFormat format_;
  std::size_t origin_ = 0;  // where alignment is counted from (CDR: after the header)
  std::size_t pos_ = 0;
  Status status_;
};

class CdrWriter {
 public:
  CdrWriter();  // writes the CDR_LE encapsulation header

  void u8(std::uint8_t v);
  void i8(std::int8_t v) { u8(static_cast<std::uint8_t>(v)); }
  void boolean(bool v) { u8(v ? 1 : 0); }
  void u16(std::uint16_t v);
  void u32(std::uint32_t v);
  void i32(std::int32_t v) { u32(static_cast<std::uint32_t>(v)); }
  void u64(std::uint64_t v);
  void f64(double v);
  void f32(float v);
  void string(std::string_view v);
  void byte_sequence(std::string_view v);

  const std::string& bytes() const { return out_; }
  std::string take() { return std::move(out_); }

 private:
  void align(std::size_t n);
  std::string out_;
};

}  // namespace fleetmap::rosbag
