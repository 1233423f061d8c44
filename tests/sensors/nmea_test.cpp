// NMEA 0183: the four sentence types, checksums, every field's bounds, and
// the stream splitter's accounting of what it rejects.
#include "sensors/nmea.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <string>

namespace fleetmap::sensors {
namespace {

// "$" + body + "*hh" with the right checksum.
std::string sentence(const std::string& body) {
  unsigned sum = 0;
  for (char c : body) sum ^= static_cast<unsigned char>(c);
  char hex[4];
  std::snprintf(hex, sizeof hex, "%02X", sum);
  return "$" + body + "*" + hex;
}

TEST(Nmea, ParsesRmc) {
  // The classic example sentence (NMEA 0183 references): its checksum is 6A.
  const auto m = parse_nmea_sentence("$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A\r\n");
  ASSERT_TRUE(m.ok()) << m.status();
  const auto& r = std::get<NmeaRmc>(*m);
  EXPECT_TRUE(r.valid);
  EXPECT_EQ(r.time.hour, 12);
  EXPECT_EQ(r.time.minute, 35);
  EXPECT_DOUBLE_EQ(r.time.second, 19.0);
  EXPECT_NEAR(r.lat_deg, 48.0 + 7.038 / 60.0, 1e-12);
  EXPECT_NEAR(r.lon_deg, 11.0 + 31.0 / 60.0, 1e-12);
  EXPECT_NEAR(*r.speed_mps, 22.4 * 1852.0 / 3600.0, 1e-12);
  EXPECT_DOUBLE_EQ(*r.course_deg, 84.4);
  ASSERT_TRUE(r.date);
  EXPECT_EQ(r.date->year, 1994);
  EXPECT_EQ(r.date->month, 3);
  EXPECT_EQ(r.date->day, 23);
  // Southern and western hemispheres, a GNSS talker, NMEA 4.1's extra fields, no fix yet.
  const auto s = parse_nmea_sentence(sentence("GNRMC,000001.50,A,3351.5000,S,15112.3000,W,,,290224,,,A,V"));
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_NEAR(std::get<NmeaRmc>(*s).lat_deg, -(33 + 51.5 / 60), 1e-12);
  EXPECT_NEAR(std::get<NmeaRmc>(*s).lon_deg, -(151 + 12.3 / 60), 1e-12);
  EXPECT_EQ(std::get<NmeaRmc>(*s).date->year, 2024);
  EXPECT_FALSE(std::get<NmeaRmc>(*s).speed_mps);
  const auto v = parse_nmea_sentence(sentence("GPRMC,235959,V,,,,,,,010100,,"));
  ASSERT_TRUE(v.ok()) << v.status();
  EXPECT_FALSE(std::get<NmeaRmc>(*v).valid);
  EXPECT_FALSE(std::get<NmeaRmc>(*v).has_position);
}

TEST(Nmea, ParsesGgaHdtThs) {
  const auto g =
      parse_nmea_sentence(sentence("GPGGA,092750.000,5321.6802,N,00630.3372,W,4,12,0.8,54.7,M,55.2,M,1.0,0000"));
  ASSERT_TRUE(g.ok()) << g.status();
  const auto& gga = std::get<NmeaGga>(*g);
  EXPECT_EQ(gga.quality, 4);
  EXPECT_EQ(gga.satellites, 12);
  EXPECT_DOUBLE_EQ(*gga.hdop, 0.8);
  EXPECT_DOUBLE_EQ(*gga.altitude_msl_m, 54.7);
  EXPECT_DOUBLE_EQ(*gga.geoid_separation_m, 55.2);
  EXPECT_NEAR(gga.lon_deg, -(6 + 30.3372 / 60), 1e-12);
  const auto h = parse_nmea_sentence(sentence("HEHDT,274.07,T"));
  ASSERT_TRUE(h.ok()) << h.status();
  EXPECT_DOUBLE_EQ(std::get<NmeaHeading>(*h).heading_deg, 274.07);
  EXPECT_TRUE(std::get<NmeaHeading>(*h).valid);
  const auto t = parse_nmea_sentence(sentence("INTHS,12.5,V"));
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_FALSE(std::get<NmeaHeading>(*t).valid);
  const auto a = parse_nmea_sentence(sentence("INTHS,359.99,A"));
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(std::get<NmeaHeading>(*a).valid);
}

TEST(Nmea, RejectsBadChecksumsAndFields) {
  // Checksums: wrong, missing, not hex, lower-case accepted.
  EXPECT_EQ(parse_nmea_sentence("$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6B").status().code(),
            StatusCode::kDataLoss);
  EXPECT_EQ(parse_nmea_sentence("$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W").status().code(),
            StatusCode::kDataLoss);
  EXPECT_EQ(parse_nmea_sentence("$GPHDT,1.0,T*ZZ").status().code(), StatusCode::kDataLoss);
  EXPECT_TRUE(parse_nmea_sentence("$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6a").ok());
  // Each field out of its bounds, with a valid checksum.
  const char* bad[] = {
      "GPRMC,243519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W",     // hour 24
      "GPRMC,126019,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W",     // minute 60
      "GPRMC,123561,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W",     // second 61
      "GPRMC,123519,X,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W",     // status
      "GPRMC,123519,A,9107.038,N,01131.000,E,022.4,084.4,230394,003.1,W",     // latitude 91
      "GPRMC,123519,A,4860.000,N,01131.000,E,022.4,084.4,230394,003.1,W",     // 60 minutes
      "GPRMC,123519,A,4807.038,Q,01131.000,E,022.4,084.4,230394,003.1,W",     // hemisphere
      "GPRMC,123519,A,4807.038,N,18131.000,E,022.4,084.4,230394,003.1,W",     // longitude 181
      "GPRMC,123519,A,-4807.03,N,01131.000,E,022.4,084.4,230394,003.1,W",     // signed
      "GPRMC,123519,A,4807.038,N,01131.000,E,-22.4,084.4,230394,003.1,W",     // negative speed
      "GPRMC,123519,A,4807.038,N,01131.000,E,022.4,360.0,230394,003.1,W",     // course 360
      "GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,300294,003.1,W",     // 30 February
      "GPRMC,123519,A,4807.038,N,01131.000,E,inf,084.4,230394,003.1,W",       // not a number
      "GPRMC,123519,A,4807.038,N,01131.000,E,1e3,084.4,230394,003.1,W",       // exponent
      "GPRMC,123519,A,4807.038,N,01131.000,E",                                // too few fields
      "GPGGA,092750.000,5321.6802,N,00630.3372,W,x,12,0.8,54.7,M,55.2,M,,",   // quality
      "GPGGA,092750.000,5321.6802,N,00630.3372,W,1,12,0.8,54.7,F,55.2,M,,",   // altitude unit
      "GPGGA,092750.000,5321.6802,N,00630.3372,W,1,999,0.8,54.7,M,55.2,M,,",  // satellites
      "GPHDT,360.0,T",                                                        // heading 360
      "GPHDT,12.0,M",                                                         // magnetic
      "INTHS,12.0,Q",                                                         // THS mode
      "GPR,1",                                                                // address
  };
  for (const char* body : bad) {
    const auto r = parse_nmea_sentence(sentence(body));
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << body << ": " << r.status();
  }
  EXPECT_EQ(parse_nmea_sentence(sentence("GPGSV,3,1,11,03,03,111,00")).status().code(), StatusCode::kUnimplemented);
  EXPECT_EQ(parse_nmea_sentence(sentence(std::string("GPHDT,") + std::string(130, '1') + ",T")).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(parse_nmea_sentence("GPHDT,1.0,T*00").status().code(), StatusCode::kInvalidArgument);  // no '$'
  EXPECT_EQ(parse_nmea_sentence("").status().code(), StatusCode::kInvalidArgument);
  std::string with_control = sentence("GPHDT,1.0,T");
  with_control[3] = '\x01';
  EXPECT_NE(parse_nmea_sentence(with_control).status().code(), StatusCode::kOk);
}

TEST(NmeaStream, SplitsAndCountsWhatItRejects) {
  NmeaStreamParser parser;
  std::vector<NmeaMessage> out;
  std::string stream = "garbage\x01\x02" + sentence("GPHDT,10.0,T") + "\r\n" +
                       "$GPHDT,11.0,T*00\r\n" +              // checksum error
                       sentence("GPGSV,3,1,11") + "\r\n" +   // unsupported
                       sentence("GPHDT,400.0,T") + "\r\n" +  // malformed
                       "$GPHDT,12" +                         // cut short by the next '$'
                       sentence("GPHDT,13.0,T") + "\n" + "$" + std::string(300, '9') + "\n" +  // too long
                       sentence("GPGGA,092750,5321.6802,N,00630.3372,W,1,08,1.0,54.7,M,55.2,M,,");
  // Fed in small pieces: sentences may straddle calls.
  for (std::size_t i = 0; i < stream.size(); i += 7) parser.feed(std::string_view(stream).substr(i, 7), out);
  parser.feed("\r\n", out);
  ASSERT_EQ(out.size(), 3u);
  EXPECT_DOUBLE_EQ(std::get<NmeaHeading>(out[0]).heading_deg, 10.0);
  EXPECT_DOUBLE_EQ(std::get<NmeaHeading>(out[1]).heading_deg, 13.0);
  EXPECT_TRUE(std::holds_alternative<NmeaGga>(out[2]));
  const NmeaCounters& c = parser.counters();
  EXPECT_EQ(c.sentences, 3u);
  EXPECT_EQ(c.checksum_errors, 1u);
  EXPECT_EQ(c.unsupported, 1u);
  EXPECT_EQ(c.malformed, 3u);  // bad heading, cut short, too long
  EXPECT_EQ(c.garbage_bytes, 9u);
}

}  // namespace
}  // namespace fleetmap::sensors
