// Fuzz target: NMEA 0183 sentences as a GNSS receiver's serial line or a
// Velodyne position packet delivers them (sensors/nmea.hpp): the input as
// one sentence, and as a stream fed in uneven pieces. Parsed values must lie
// within their fields' bounds, the stream's counters must add up, and an RMC
// that parses must format and parse back to the same fix.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>
#include <variant>
#include <vector>

#include "sensors/nmea.hpp"

namespace {

using namespace fleetmap::sensors;

void check(const NmeaMessage& m) {
  if (const auto* r = std::get_if<NmeaRmc>(&m)) {
    if (std::abs(r->lat_deg) > 90.0 || std::abs(r->lon_deg) > 180.0) std::abort();
    if (r->course_deg && (*r->course_deg < 0.0 || *r->course_deg >= 360.0)) std::abort();
    if (r->time.hour > 23 || r->time.minute > 59 || !(r->time.second < 61.0)) std::abort();
    if (r->has_position && r->valid) {
      const auto back = parse_nmea_sentence(format_nmea_rmc(*r));
      if (!back.ok()) std::abort();
      const auto& b = std::get<NmeaRmc>(*back);
      if (std::abs(b.lat_deg - r->lat_deg) > 1e-8 || std::abs(b.lon_deg - r->lon_deg) > 1e-8) std::abort();
    }
  } else if (const auto* g = std::get_if<NmeaGga>(&m)) {
    if (std::abs(g->lat_deg) > 90.0 || std::abs(g->lon_deg) > 180.0 || g->quality > 9) std::abort();
  } else if (const auto* h = std::get_if<NmeaHeading>(&m)) {
    if (h->heading_deg < 0.0 || h->heading_deg >= 360.0) std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto one = parse_nmea_sentence(text);
  if (one.ok()) check(*one);

  NmeaStreamParser parser;
  std::vector<NmeaMessage> out;
  std::size_t at = 0, step = 1;
  while (at < text.size()) {
    const std::size_t n = std::min(step, text.size() - at);
    parser.feed(text.substr(at, n), out);
    at += n;
    step = step * 3 % 17 + 1;
  }
  parser.feed("\n", out);
  for (const NmeaMessage& m : out) check(m);
  const NmeaCounters& c = parser.counters();
  if (c.sentences != out.size()) std::abort();
  if (c.garbage_bytes > size) std::abort();
  return 0;
}
