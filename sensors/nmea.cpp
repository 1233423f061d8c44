#include "sensors/nmea.hpp"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <string>

namespace fleetmap::sensors {

namespace {

constexpr std::size_t kMaxFields = 24;

struct Fields {
  std::array<std::string_view, kMaxFields> f;
  std::size_t count = 0;
  std::string_view at(std::size_t i) const { return i < count ? f[i] : std::string_view(); }
};

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  return -1;
}

// Digits with at most one '.' and a leading sign: std::from_chars alone would
// also take "inf", "nan" and exponents.
std::optional<double> parse_number(std::string_view s) {
  if (s.empty() || s.size() > 20) return std::nullopt;
  bool dot = false, digit = false;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (c >= '0' && c <= '9') {
      digit = true;
    } else if (c == '.' && !dot) {
      dot = true;
    } else if ((c == '-' || c == '+') && i == 0) {
    } else {
      return std::nullopt;
    }
  }
  if (!digit) return std::nullopt;
  if (s[0] == '+') s.remove_prefix(1);
  double v = 0.0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v, std::chars_format::fixed);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

std::optional<int> parse_int(std::string_view s, int lo, int hi) {
  if (s.empty() || s.size() > 9) return std::nullopt;
  int v = 0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || v < lo || v > hi) return std::nullopt;
  return v;
}

Status bad(std::string_view type, const char* what) {
  return InvalidArgument("nmea " + std::string(type) + ": " + what);
}

// hhmmss[.sss]
std::optional<NmeaUtcTime> parse_time(std::string_view s) {
  if (s.size() < 6) return std::nullopt;
  NmeaUtcTime t;
  const auto h = parse_int(s.substr(0, 2), 0, 23);
  const auto m = parse_int(s.substr(2, 2), 0, 59);
  const auto sec = parse_number(s.substr(4));
  if (!h || !m || !sec || s[4] == '-' || s[4] == '+' || *sec < 0.0 || *sec >= 61.0) return std::nullopt;
  t.hour = *h;
  t.minute = *m;
  t.second = *sec;
  return t;
}

// ddmmyy; two-digit years 80..99 are 19xx (GPS started in 1980).
std::optional<NmeaDate> parse_date(std::string_view s) {
  if (s.size() != 6) return std::nullopt;
  const auto d = parse_int(s.substr(0, 2), 1, 31);
  const auto m = parse_int(s.substr(2, 2), 1, 12);
  const auto y = parse_int(s.substr(4, 2), 0, 99);
  if (!d || !m || !y) return std::nullopt;
  static const int kDays[12] = {31, 29, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  if (*d > kDays[*m - 1]) return std::nullopt;
  return NmeaDate{*y >= 80 ? 1900 + *y : 2000 + *y, *m, *d};
}

// (d)ddmm.mmmm + hemisphere -> signed degrees; nullopt when malformed or out of range.
std::optional<double> parse_angle(std::string_view value, std::string_view hemisphere, double max_deg, char positive,
                                  char negative) {
  if (hemisphere.size() != 1 || (hemisphere[0] != positive && hemisphere[0] != negative)) return std::nullopt;
  const auto v = parse_number(value);
  if (!v || *v < 0.0 || value[0] == '-' || value[0] == '+') return std::nullopt;
  const double degrees = std::floor(*v / 100.0);
  const double minutes = *v - degrees * 100.0;
  if (minutes >= 60.0) return std::nullopt;
  const double d = degrees + minutes / 60.0;
  if (d > max_deg) return std::nullopt;
  return hemisphere[0] == negative ? -d : d;
}

Result<NmeaMessage> parse_rmc(const Fields& f) {
  // $xxRMC,time,status,lat,N,lon,E,speed_kn,course,date,magvar,E[,mode[,nav status]]
  if (f.count < 10) return bad("RMC", "too few fields");
  NmeaRmc r;
  const auto t = parse_time(f.at(1));
  if (!t) return bad("RMC", "bad time");
  r.time = *t;
  const std::string_view status = f.at(2);
  if (status != "A" && status != "V") return bad("RMC", "status is neither A nor V");
  r.valid = status == "A";
  if (!f.at(3).empty() || !f.at(5).empty()) {
    const auto lat = parse_angle(f.at(3), f.at(4), 90.0, 'N', 'S');
    const auto lon = parse_angle(f.at(5), f.at(6), 180.0, 'E', 'W');
    if (!lat || !lon) return bad("RMC", "bad latitude or longitude");
    r.has_position = true;
    r.lat_deg = *lat;
    r.lon_deg = *lon;
  }
  if (!f.at(7).empty()) {
    const auto kn = parse_number(f.at(7));
    if (!kn || *kn < 0.0 || *kn > 2000.0) return bad("RMC", "bad speed");
    r.speed_mps = *kn * 1852.0 / 3600.0;
  }
  if (!f.at(8).empty()) {
    const auto c = parse_number(f.at(8));
    if (!c || *c < 0.0 || *c >= 360.0) return bad("RMC", "bad course");
    r.course_deg = *c;
  }
  if (!f.at(9).empty()) {
    const auto d = parse_date(f.at(9));
    if (!d) return bad("RMC", "bad date");
    r.date = *d;
  }
  return NmeaMessage(r);
}

Result<NmeaMessage> parse_gga(const Fields& f) {
  // $xxGGA,time,lat,N,lon,E,quality,sats,hdop,alt,M,sep,M,age,station
  if (f.count < 12) return bad("GGA", "too few fields");
  NmeaGga g;
  const auto t = parse_time(f.at(1));
  if (!t) return bad("GGA", "bad time");
  g.time = *t;
  const auto q = parse_int(f.at(6), 0, 9);
  if (!q) return bad("GGA", "bad fix quality");
  g.quality = *q;
  if (!f.at(7).empty()) {
    const auto n = parse_int(f.at(7), 0, 255);
    if (!n) return bad("GGA", "bad satellite count");
    g.satellites = *n;
  }
  if (!f.at(2).empty() || !f.at(4).empty()) {
    const auto lat = parse_angle(f.at(2), f.at(3), 90.0, 'N', 'S');
    const auto lon = parse_angle(f.at(4), f.at(5), 180.0, 'E', 'W');
    if (!lat || !lon) return bad("GGA", "bad latitude or longitude");
    g.has_position = true;
    g.lat_deg = *lat;
    g.lon_deg = *lon;
  }
  if (!f.at(8).empty()) {
    const auto h = parse_number(f.at(8));
    if (!h || *h < 0.0 || *h > 100.0) return bad("GGA", "bad HDOP");
    g.hdop = *h;
  }
  if (!f.at(9).empty()) {
    const auto a = parse_number(f.at(9));
    if (!a || *a < -1000.0 || *a > 100000.0 || f.at(10) != "M") return bad("GGA", "bad altitude");
    g.altitude_msl_m = *a;
  }
  if (!f.at(11).empty()) {
    const auto s = parse_number(f.at(11));
    if (!s || std::abs(*s) > 200.0 || f.at(12) != "M") return bad("GGA", "bad geoid separation");
    g.geoid_separation_m = *s;
  }
  return NmeaMessage(g);
}

Result<NmeaMessage> parse_heading(const Fields& f, bool ths) {
  // $xxHDT,heading,T   |   $xxTHS,heading,mode (A autonomous, E estimated, M manual, S simulator, V not valid)
  const char* type = ths ? "THS" : "HDT";
  if (f.count < 3) return bad(type, "too few fields");
  NmeaHeading h;
  if (ths) {
    const std::string_view mode = f.at(2);
    if (mode.size() != 1 || std::string_view("AEMSV").find(mode[0]) == std::string_view::npos)
      return bad(type, "bad mode");
    h.valid = mode != "V";
  } else if (f.at(2) != "T") {
    return bad(type, "reference is not T (true)");
  }
  if (f.at(1).empty()) {
    h.valid = false;
    return NmeaMessage(h);
  }
  const auto v = parse_number(f.at(1));
  if (!v || *v < 0.0 || *v >= 360.0) return bad(type, "heading not in [0, 360)");
  h.heading_deg = *v;
  return NmeaMessage(h);
}

}  // namespace

Result<NmeaMessage> parse_nmea_sentence(std::string_view s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == '\r')) s.remove_suffix(1);
  if (s.size() > kNmeaMaxSentenceChars) return InvalidArgument("nmea: sentence longer than 128 characters");
  if (s.empty() || s[0] != '$') return InvalidArgument("nmea: sentence does not start with '$'");
  const std::size_t star = s.rfind('*');
  if (star == std::string_view::npos || star + 3 != s.size()) return DataLoss("nmea: no checksum");
  const int hi = hex_value(s[star + 1]), lo = hex_value(s[star + 2]);
  if (hi < 0 || lo < 0) return DataLoss("nmea: checksum is not two hex digits");
  unsigned sum = 0;
  for (std::size_t i = 1; i < star; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x20 || c > 0x7e || c == '$' || c == '*') return InvalidArgument("nmea: invalid character in sentence");
    sum ^= c;
  }
  if (sum != static_cast<unsigned>(hi * 16 + lo)) return DataLoss("nmea: checksum mismatch");

  Fields f;
  std::string_view body = s.substr(1, star - 1);
  while (true) {
    if (f.count == kMaxFields) return InvalidArgument("nmea: too many fields");
    const std::size_t comma = body.find(',');
    f.f[f.count++] = body.substr(0, comma);
    if (comma == std::string_view::npos) break;
    body.remove_prefix(comma + 1);
  }
  const std::string_view address = f.at(0);
  if (address.size() != 5) return InvalidArgument("nmea: address field is not 5 characters");
  const std::string_view type = address.substr(2);
  if (type == "RMC") return parse_rmc(f);
  if (type == "GGA") return parse_gga(f);
  if (type == "HDT") return parse_heading(f, false);
  if (type == "THS") return parse_heading(f, true);
  return Unimplemented("nmea: sentence type " + std::string(type) + " is not decoded");
}

namespace {

// (d)ddmm.mmmmmmm of |deg|.
void format_angle(double deg, int width, char* out, std::size_t n) {
  const double a = std::abs(deg);
  double whole = std::floor(a);
  double minutes = (a - whole) * 60.0;
  if (std::round(minutes * 1e7) >= 60.0 * 1e7) {  // 59.99999999 rounds up to the next degree
    whole += 1.0;
    minutes = 0.0;
  }
  std::snprintf(out, n, "%0*d%010.7f", width, static_cast<int>(whole), minutes);
}

// hhmmss.ss, hundredths rounded and carried into minutes and hours.
void format_time(const NmeaUtcTime& t, char* out, std::size_t n) {
  const long long centi = std::llround(t.seconds_of_day() * 100.0) % (86400LL * 100);
  std::snprintf(out, n, "%02d%02d%05.2f", static_cast<int>(centi / 360000), static_cast<int>(centi / 6000 % 60),
                static_cast<double>(centi % 6000) / 100.0);
}

std::string with_checksum(const char* body) {
  unsigned sum = 0;
  for (const char* c = body; *c; ++c) sum ^= static_cast<unsigned char>(*c);
  char out[220];
  std::snprintf(out, sizeof out, "$%s*%02X\r\n", body, sum);
  return out;
}

}  // namespace

std::string format_nmea_rmc(const NmeaRmc& r) {
  char lat[24], lon[24], time[16], date[16] = "";
  format_angle(r.lat_deg, 2, lat, sizeof lat);
  format_angle(r.lon_deg, 3, lon, sizeof lon);
  format_time(r.time, time, sizeof time);
  if (r.date)
    std::snprintf(date, sizeof date, "%02d%02d%02d", r.date->day % 100, r.date->month % 100, r.date->year % 100);
  char body[180];
  std::snprintf(body, sizeof body, "GPRMC,%s,%c,%s,%c,%s,%c,%.3f,%.2f,%s,,,A", time, r.valid ? 'A' : 'V',
                r.has_position ? lat : "", r.lat_deg < 0 ? 'S' : 'N', r.has_position ? lon : "",
                r.lon_deg < 0 ? 'W' : 'E', r.speed_mps.value_or(0.0) * 3600.0 / 1852.0, r.course_deg.value_or(0.0),
                date);
  return with_checksum(body);
}

std::string format_nmea_gga(const NmeaGga& g) {
  char lat[24], lon[24], time[16];
  format_angle(g.lat_deg, 2, lat, sizeof lat);
  format_angle(g.lon_deg, 3, lon, sizeof lon);
  format_time(g.time, time, sizeof time);
  char body[180];
  std::snprintf(body, sizeof body, "GPGGA,%s,%s,%c,%s,%c,%d,%02d,%.2f,%.3f,M,%.3f,M,,", time, g.has_position ? lat : "",
                g.lat_deg < 0 ? 'S' : 'N', g.has_position ? lon : "", g.lon_deg < 0 ? 'W' : 'E',
                std::clamp(g.quality, 0, 9), std::clamp(g.satellites, 0, 99),
                std::clamp(g.hdop.value_or(1.0), 0.0, 99.0),
                std::clamp(g.altitude_msl_m.value_or(0.0), -999.0, 99999.0),
                std::clamp(g.geoid_separation_m.value_or(0.0), -199.0, 199.0));
  return with_checksum(body);
}

std::string format_nmea_hdt(double heading_deg) {
  double h = std::fmod(heading_deg, 360.0);
  if (h < 0.0) h += 360.0;
  if (std::round(h * 1000.0) >= 360000.0) h = 0.0;
  char body[40];
  std::snprintf(body, sizeof body, "GPHDT,%.3f,T", h);
  return with_checksum(body);
}

void NmeaStreamParser::feed(std::string_view bytes, std::vector<NmeaMessage>& out) {
  for (const char c : bytes) {
    if (c == '$') {
      if (in_sentence_) ++counters_.malformed;  // a sentence cut short by the next one
      in_sentence_ = true;
      overflow_ = false;
      length_ = 0;
      buffer_[length_++] = c;
      continue;
    }
    if (!in_sentence_) {
      if (c != '\r' && c != '\n' && c != '\0') ++counters_.garbage_bytes;
      continue;
    }
    if (c == '\r' || c == '\n' || c == '\0') {
      finish_sentence(out);
      continue;
    }
    if (length_ >= kNmeaMaxSentenceChars) {
      overflow_ = true;
      continue;
    }
    buffer_[length_++] = c;
  }
}

void NmeaStreamParser::finish_sentence(std::vector<NmeaMessage>& out) {
  in_sentence_ = false;
  if (overflow_) {
    ++counters_.malformed;
    return;
  }
  auto m = parse_nmea_sentence(std::string_view(buffer_, length_));
  if (m.ok()) {
    ++counters_.sentences;
    out.push_back(*m);
  } else if (m.status().code() == StatusCode::kDataLoss) {
    ++counters_.checksum_errors;
  } else if (m.status().code() == StatusCode::kUnimplemented) {
    ++counters_.unsupported;
  } else {
    ++counters_.malformed;
  }
}

}  // namespace fleetmap::sensors
