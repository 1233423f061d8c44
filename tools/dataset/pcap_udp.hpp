// UDP datagrams out of (and into) libpcap capture files, for Velodyne
// captures (tools/dataset/velodyne_import.hpp) and the tests that make them.
//
// Reading: Ethernet (with one 802.1Q tag), Linux cooked (SLL), raw IPv4 and
// BSD loopback link types; IPv4 only. Frames that are not IPv4/UDP, IPv4
// fragments (a Velodyne datagram always fits one frame), frames cut by the
// capture's snap length and frames with inconsistent headers are skipped and
// counted, never returned. A file that ends inside a record is an error
// naming the byte offset of the last complete record.
// Writing: Ethernet + IPv4 + UDP frames, as a Velodyne sends them
// (192.168.1.201 -> 255.255.255.255), microsecond timestamps.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "storage/status.hpp"

namespace fleetmap::dataset {

struct PcapUdpDatagram {
  double capture_time_s = 0.0;  // the capture's timestamp (Unix time of the host clock)
  std::uint16_t source_port = 0;
  std::uint16_t destination_port = 0;
  const std::uint8_t* payload = nullptr;  // valid until the next call to next()
  std::size_t size = 0;
  std::uint64_t record_offset = 0;  // byte offset of the record in the file
};

struct PcapReadCounters {
  std::uint64_t frames = 0;
  std::uint64_t udp = 0;          // datagrams returned
  std::uint64_t not_ipv4 = 0;     // other link or network protocols (ARP, IPv6 ...)
  std::uint64_t not_udp = 0;      // IPv4 but TCP, ICMP ...
  std::uint64_t fragments = 0;    // IPv4 fragments
  std::uint64_t snapped = 0;      // captured length shorter than the frame
  std::uint64_t bad_headers = 0;  // lengths that do not add up
  // IPv4 total length beyond the whole frame while the UDP length fits: read
  // by the UDP length (VeloView writes position packets so).
  std::uint64_t ip_length_overstated = 0;
};

class PcapUdpReader {
 public:
  // kNotFound for a missing file, kInvalidArgument for a file that is not a
  // pcap capture or has an unsupported link type.
  static Result<PcapUdpReader> open(const std::string& path);
  PcapUdpReader(PcapUdpReader&&) noexcept;
  PcapUdpReader& operator=(PcapUdpReader&&) noexcept;
  ~PcapUdpReader();

  // The next UDP datagram: true, or false at the end of the file.
  // kDataLoss for a truncated or corrupt file, with the byte offset.
  Result<bool> next(PcapUdpDatagram& out);
  const PcapReadCounters& counters() const { return counters_; }

 private:
  PcapUdpReader() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  PcapReadCounters counters_;
};

class PcapUdpWriter {
 public:
  static Result<PcapUdpWriter> create(const std::string& path);
  PcapUdpWriter(PcapUdpWriter&&) noexcept;
  PcapUdpWriter& operator=(PcapUdpWriter&&) noexcept;
  ~PcapUdpWriter();

  // One Ethernet frame; kInvalidArgument for a payload beyond one frame (1472 bytes).
  Status write(double time_s, std::uint16_t source_port, std::uint16_t destination_port, const std::uint8_t* payload,
               std::size_t size);
  // A raw Ethernet frame as given (tests: frames that are not UDP).
  Status write_frame(double time_s, const std::uint8_t* frame, std::size_t size);
  // Flushes and closes (also done by the destructor, ignoring errors).
  Status close();

 private:
  PcapUdpWriter() = default;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace fleetmap::dataset
