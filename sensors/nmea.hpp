// NMEA 0183 sentences from GNSS receivers and INS: GGA (fix), RMC (minimum
// recommended data, the sentence a Velodyne echoes in its position packets),
// HDT and THS (true heading). Any two-letter talker (GP, GN, GL, GA, HE, IN ...).
//
// A sentence is `$TTSSS,f1,f2,...*hh` where hh is the XOR of every character
// between `$` and `*` in hex (NMEA 0183 v4.10 §5.2.1). The checksum is
// required; a sentence longer than kNmeaMaxSentenceChars is refused (the
// standard's limit is 82 with CR LF; receivers exceed it a little). Every
// field is range-checked: latitude within 90, longitude within 180, minutes
// below 60, time of day, calendar date, heading in [0, 360).
//
// Parsing allocates nothing. Thread safety: the functions are pure;
// NmeaStreamParser is one thread at a time.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "storage/status.hpp"

namespace fleetmap::sensors {

inline constexpr std::size_t kNmeaMaxSentenceChars = 128;  // from '$' to the checksum, CR LF excluded

struct NmeaUtcTime {
  int hour = 0, minute = 0;
  double second = 0.0;  // [0, 61): leap second allowed
  double seconds_of_day() const { return hour * 3600.0 + minute * 60.0 + second; }
};

struct NmeaDate {
  int year = 2000, month = 1, day = 1;
};

struct NmeaRmc {
  NmeaUtcTime time;
  bool valid = false;  // status A (data valid) vs V (warning)
  bool has_position = false;
  double lat_deg = 0.0, lon_deg = 0.0;
  std::optional<double> speed_mps;   // over ground (knots in the sentence)
  std::optional<double> course_deg;  // track made good, true, [0, 360)
  std::optional<NmeaDate> date;
};

struct NmeaGga {
  NmeaUtcTime time;
  int quality = 0;  // 0 invalid, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, 6 dead reckoning ...
  int satellites = 0;
  bool has_position = false;
  double lat_deg = 0.0, lon_deg = 0.0;
  std::optional<double> hdop;
  std::optional<double> altitude_msl_m;      // above mean sea level
  std::optional<double> geoid_separation_m;  // ellipsoid height = MSL altitude + separation
};

// HDT or THS: true heading, degrees clockwise from north.
struct NmeaHeading {
  double heading_deg = 0.0;  // [0, 360)
  bool valid = true;         // THS mode 'V' (not valid) or an empty field: false
};

using NmeaMessage = std::variant<NmeaRmc, NmeaGga, NmeaHeading>;

// One sentence, with or without trailing CR LF. kDataLoss for a missing or
// wrong checksum, kInvalidArgument for a malformed or out-of-range field,
// kUnimplemented for a well-formed sentence of another type.
Result<NmeaMessage> parse_nmea_sentence(std::string_view sentence);

// `$GPRMC,...*hh\r\n` for tests and for replaying a recording as a receiver
// would send it: time to 0.01 s, angles to 1e-7 minutes (0.2 mm).
std::string format_nmea_rmc(const NmeaRmc& rmc);
// `$GPGGA` (altitudes to 1 mm, HDOP to 0.01) and `$GPHDT` (heading to 0.001 deg).
std::string format_nmea_gga(const NmeaGga& gga);
std::string format_nmea_hdt(double heading_deg);

struct NmeaCounters {
  std::uint64_t sentences = 0;        // parsed and returned
  std::uint64_t checksum_errors = 0;  // missing or wrong checksum
  std::uint64_t malformed = 0;        // bad fields, or too long
  std::uint64_t unsupported = 0;      // other sentence types
  std::uint64_t garbage_bytes = 0;    // bytes outside any sentence
};

// Splits a byte stream (a serial line, a UDP payload) into sentences and
// parses them; bad ones are counted and skipped, never returned.
class NmeaStreamParser {
 public:
  // Appends the messages completed by `bytes` to `out`.
  void feed(std::string_view bytes, std::vector<NmeaMessage>& out);
  const NmeaCounters& counters() const { return counters_; }

 private:
  void finish_sentence(std::vector<NmeaMessage>& out);
  char buffer_[kNmeaMaxSentenceChars + 1] = {};
  std::size_t length_ = 0;
  bool in_sentence_ = false;
  bool overflow_ = false;
  NmeaCounters counters_;
};

}  // namespace fleetmap::sensors
