#include "tools/dataset/pcap_udp.hpp"

#include <pcap/pcap.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

namespace fleetmap::dataset {

namespace {

std::uint16_t be16(const std::uint8_t* p) { return static_cast<std::uint16_t>((p[0] << 8) | p[1]); }
void put_be16(std::uint8_t* p, std::uint16_t v) {
  p[0] = static_cast<std::uint8_t>(v >> 8);
  p[1] = static_cast<std::uint8_t>(v & 0xff);
}

constexpr std::size_t kEthernetHeader = 14, kIpv4Header = 20, kUdpHeader = 8;
constexpr std::size_t kMaxUdpPayload = 1500 - kIpv4Header - kUdpHeader;

}  // namespace

struct PcapUdpReader::Impl {
  pcap_t* pcap = nullptr;
  int link = 0;
  std::string path;
  std::uint64_t last_good_offset = 24;  // after the file header
  ~Impl() {
    if (pcap) pcap_close(pcap);
  }
};

PcapUdpReader::PcapUdpReader(PcapUdpReader&&) noexcept = default;
PcapUdpReader& PcapUdpReader::operator=(PcapUdpReader&&) noexcept = default;
PcapUdpReader::~PcapUdpReader() = default;

Result<PcapUdpReader> PcapUdpReader::open(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return NotFound("pcap " + path + ": no such file");
  char errbuf[PCAP_ERRBUF_SIZE] = {};
  pcap_t* p = pcap_open_offline_with_tstamp_precision(path.c_str(), PCAP_TSTAMP_PRECISION_MICRO, errbuf);
  if (!p) return InvalidArgument("pcap " + path + ": " + errbuf);
  PcapUdpReader r;
  r.impl_ = std::make_unique<Impl>();
  r.impl_->pcap = p;
  r.impl_->path = path;
  r.impl_->link = pcap_datalink(p);
  switch (r.impl_->link) {
    case DLT_EN10MB:
    case DLT_LINUX_SLL:
    case DLT_RAW:
    case DLT_IPV4:
    case DLT_NULL:
    case DLT_LOOP: break;
    default:
      return InvalidArgument("pcap " + path + ": link type " + std::to_string(r.impl_->link) +
                             " is not supported (Ethernet, Linux cooked, raw IPv4, loopback are)");
  }
  return r;
}

Result<bool> PcapUdpReader::next(PcapUdpDatagram& out) {
  Impl& m = *impl_;
  while (true) {
    FILE* f = pcap_file(m.pcap);
    const long before = f ? std::ftell(f) : -1;
    if (before >= 0) m.last_good_offset = static_cast<std::uint64_t>(before);
    pcap_pkthdr* header = nullptr;
    const std::uint8_t* data = nullptr;
    const int rc = pcap_next_ex(m.pcap, &header, &data);
    if (rc == PCAP_ERROR_BREAK) return false;  // end of file
    if (rc != 1)
      return DataLoss("pcap " + m.path + ": " + pcap_geterr(m.pcap) + " (after the record at byte " +
                      std::to_string(m.last_good_offset) + ")");
    ++counters_.frames;
    if (header->caplen < header->len) {
      ++counters_.snapped;
      continue;
    }
    std::size_t n = header->caplen;
    const std::uint8_t* p = data;
    // Link layer -> IPv4.
    std::uint16_t ether_type = 0x0800;
    if (m.link == DLT_EN10MB) {
      if (n < kEthernetHeader) {
        ++counters_.bad_headers;
        continue;
      }
      ether_type = be16(p + 12);
      p += kEthernetHeader;
      n -= kEthernetHeader;
      if (ether_type == 0x8100) {  // one 802.1Q VLAN tag
        if (n < 4) {
          ++counters_.bad_headers;
          continue;
        }
        ether_type = be16(p + 2);
        p += 4;
        n -= 4;
      }
    } else if (m.link == DLT_LINUX_SLL) {
      if (n < 16) {
        ++counters_.bad_headers;
        continue;
      }
      ether_type = be16(p + 14);
      p += 16;
      n -= 16;
    } else if (m.link == DLT_NULL || m.link == DLT_LOOP) {
      if (n < 4) {
        ++counters_.bad_headers;
        continue;
      }
      // The address family in host (NULL) or network (LOOP) order; 2 = AF_INET.
      const bool inet = (p[0] == 2 && p[1] == 0 && p[2] == 0 && p[3] == 0) || (p[0] == 0 && p[3] == 2);
      ether_type = inet ? 0x0800 : 0;
      p += 4;
      n -= 4;
    }
    if (ether_type != 0x0800 || n < 1 || (p[0] >> 4) != 4) {
      ++counters_.not_ipv4;
      continue;
    }
    const std::size_t ihl = static_cast<std::size_t>(p[0] & 0x0f) * 4;
    if (ihl < kIpv4Header || n < ihl) {
      ++counters_.bad_headers;
      continue;
    }
    std::size_t total = be16(p + 2);
    if (total > n && n >= ihl + kUdpHeader && be16(p + ihl + 4) <= n - ihl) {
      // The frame is whole (snapped ones are skipped above) and its UDP length
      // fits: VeloView's packet writer gives position packets the data
      // packets' IPv4 length (1234), so the UDP length decides.
      ++counters_.ip_length_overstated;
      total = n;
    }
    if (total < ihl || total > n) {
      ++counters_.bad_headers;
      continue;
    }
    const std::uint16_t fragment = be16(p + 6);
    if ((fragment & 0x2000) != 0 || (fragment & 0x1fff) != 0) {
      ++counters_.fragments;
      continue;
    }
    if (p[9] != 17) {
      ++counters_.not_udp;
      continue;
    }
    const std::uint8_t* udp = p + ihl;
    const std::size_t udp_room = total - ihl;
    if (udp_room < kUdpHeader) {
      ++counters_.bad_headers;
      continue;
    }
    const std::size_t udp_length = be16(udp + 4);
    if (udp_length < kUdpHeader || udp_length > udp_room) {
      ++counters_.bad_headers;
      continue;
    }
    out.capture_time_s = static_cast<double>(header->ts.tv_sec) + static_cast<double>(header->ts.tv_usec) * 1e-6;
    out.source_port = be16(udp);
    out.destination_port = be16(udp + 2);
    out.payload = udp + kUdpHeader;
    out.size = udp_length - kUdpHeader;
    out.record_offset = m.last_good_offset;
    ++counters_.udp;
    return true;
  }
}

struct PcapUdpWriter::Impl {
  pcap_t* pcap = nullptr;
  pcap_dumper_t* dumper = nullptr;
  std::string path;
  std::uint16_t ip_id = 0;
  std::uint8_t frame[kEthernetHeader + kIpv4Header + kUdpHeader + kMaxUdpPayload] = {};
  void close_quietly() {
    if (dumper) pcap_dump_close(dumper);
    if (pcap) pcap_close(pcap);
    dumper = nullptr;
    pcap = nullptr;
  }
  ~Impl() { close_quietly(); }
};

PcapUdpWriter::PcapUdpWriter(PcapUdpWriter&&) noexcept = default;
PcapUdpWriter& PcapUdpWriter::operator=(PcapUdpWriter&&) noexcept = default;
PcapUdpWriter::~PcapUdpWriter() = default;

Result<PcapUdpWriter> PcapUdpWriter::create(const std::string& path) {
  PcapUdpWriter w;
  w.impl_ = std::make_unique<Impl>();
  w.impl_->path = path;
  w.impl_->pcap = pcap_open_dead_with_tstamp_precision(DLT_EN10MB, 65535, PCAP_TSTAMP_PRECISION_MICRO);
  if (!w.impl_->pcap) return Internal("pcap " + path + ": pcap_open_dead failed");
  w.impl_->dumper = pcap_dump_open(w.impl_->pcap, path.c_str());
  if (!w.impl_->dumper) return InvalidArgument("pcap " + path + ": " + pcap_geterr(w.impl_->pcap));
  return w;
}

Status PcapUdpWriter::write(double time_s, std::uint16_t source_port, std::uint16_t destination_port,
                            const std::uint8_t* payload, std::size_t size) {
  Impl& m = *impl_;
  if (!m.dumper) return FailedPrecondition("pcap " + m.path + ": closed");
  if (size > kMaxUdpPayload) return InvalidArgument("pcap: UDP payload of " + std::to_string(size) + " bytes");
  if (!(time_s >= 0.0) || !std::isfinite(time_s)) return InvalidArgument("pcap: bad timestamp");
  std::uint8_t* f = m.frame;
  std::memset(f, 0xff, 6);                                                  // broadcast destination MAC
  const std::uint8_t source_mac[6] = {0x60, 0x76, 0x88, 0x00, 0x00, 0x01};  // a Velodyne OUI
  std::memcpy(f + 6, source_mac, 6);
  put_be16(f + 12, 0x0800);
  std::uint8_t* ip = f + kEthernetHeader;
  std::memset(ip, 0, kIpv4Header);
  ip[0] = 0x45;
  put_be16(ip + 2, static_cast<std::uint16_t>(kIpv4Header + kUdpHeader + size));
  put_be16(ip + 4, m.ip_id++);
  put_be16(ip + 6, 0x4000);  // don't fragment
  ip[8] = 64;
  ip[9] = 17;
  const std::uint8_t source_ip[4] = {192, 168, 1, 201};
  std::memcpy(ip + 12, source_ip, 4);
  std::memset(ip + 16, 0xff, 4);
  std::uint32_t sum = 0;
  for (std::size_t i = 0; i < kIpv4Header; i += 2) sum += be16(ip + i);
  while (sum >> 16) sum = (sum & 0xffff) + (sum >> 16);
  put_be16(ip + 10, static_cast<std::uint16_t>(~sum & 0xffff));
  std::uint8_t* udp = ip + kIpv4Header;
  put_be16(udp, source_port);
  put_be16(udp + 2, destination_port);
  put_be16(udp + 4, static_cast<std::uint16_t>(kUdpHeader + size));
  put_be16(udp + 6, 0);  // no checksum (allowed for IPv4)
  if (size > 0) std::memcpy(udp + kUdpHeader, payload, size);
  return write_frame(time_s, f, kEthernetHeader + kIpv4Header + kUdpHeader + size);
}

Status PcapUdpWriter::write_frame(double time_s, const std::uint8_t* frame, std::size_t size) {
  Impl& m = *impl_;
  if (!m.dumper) return FailedPrecondition("pcap " + m.path + ": closed");
  if (!(time_s >= 0.0) || !std::isfinite(time_s)) return InvalidArgument("pcap: bad timestamp");
  if (size > 65535) return InvalidArgument("pcap: frame beyond the snap length");
  pcap_pkthdr h{};
  const double whole = std::floor(time_s);
  h.ts.tv_sec = static_cast<time_t>(whole);
  h.ts.tv_usec = static_cast<suseconds_t>(std::lround((time_s - whole) * 1e6));
  if (h.ts.tv_usec >= 1000000) {
    h.ts.tv_sec += 1;
    h.ts.tv_usec -= 1000000;
  }
  h.caplen = h.len = static_cast<bpf_u_int32>(size);
  pcap_dump(reinterpret_cast<u_char*>(m.dumper), &h, frame);
  return Status::Ok();
}

Status PcapUdpWriter::close() {
  Impl& m = *impl_;
  if (!m.dumper) return Status::Ok();
  const bool flushed = pcap_dump_flush(m.dumper) == 0;
  m.close_quietly();
  if (!flushed) return DataLoss("pcap " + m.path + ": write failed");
  return Status::Ok();
}

}  // namespace fleetmap::dataset
