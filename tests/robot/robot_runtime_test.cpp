// The robot runtime's rules on plain data (docs/robot.md): the clock policy
// (stale, offset, re-anchor, wrapped clocks), the input queue (newest sweep
// wins, skipped sweeps counted, messages merged in stamp order, late ones
// dropped) and NMEA bursts into fixes.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <thread>

#include "sensors/nmea.hpp"
#include "tools/robot/input_queue.hpp"
#include "tools/robot/nmea_fix_assembler.hpp"
#include "tools/robot/nmea_receiver.hpp"
#include "tools/robot/sensor_clock.hpp"

namespace fleetmap::tools::robot {
namespace {

using std::chrono::milliseconds;

TEST(SensorClock, DropsStaleAndOffsetStampsAndReanchorsWhenEveryStreamMoved) {
  const SteadyTime t0 = std::chrono::steady_clock::now();
  SensorClock clock(ClockSettings{1.0, 2.0}, t0);
  EXPECT_EQ(clock.check(SensorStreamId::kImu, 100.0, t0), ClockVerdict::kAccepted);  // anchors
  EXPECT_EQ(clock.check(SensorStreamId::kImu, 100.01, t0 + milliseconds(10)), ClockVerdict::kAccepted);
  EXPECT_EQ(clock.check(SensorStreamId::kImu, 100.01, t0 + milliseconds(20)), ClockVerdict::kStale);
  EXPECT_EQ(clock.check(SensorStreamId::kImu, 100.0, t0 + milliseconds(20)), ClockVerdict::kStale);
  EXPECT_NEAR(clock.estimate_s(t0 + milliseconds(510)), 100.51, 1e-6);
  // Another stream 5 s off: dropped while the IMU goes on.
  EXPECT_EQ(clock.check(SensorStreamId::kGnss, 105.0, t0 + milliseconds(30)), ClockVerdict::kOffset);
  EXPECT_EQ(clock.check(SensorStreamId::kImu, 100.04, t0 + milliseconds(40)), ClockVerdict::kAccepted);
  EXPECT_EQ(clock.check(SensorStreamId::kGnss, 105.0 + 3.0, t0 + milliseconds(3040)), ClockVerdict::kOffset)
      << "the IMU was accepted during the run: no re-anchor";
  // Every stream jumps back by 50 s: after 2 s of silence on the old timeline, re-anchored.
  const SteadyTime t1 = t0 + milliseconds(5000);
  EXPECT_EQ(clock.check(SensorStreamId::kImu, 55.0, t1), ClockVerdict::kOffset);
  EXPECT_EQ(clock.check(SensorStreamId::kImu, 56.0, t1 + milliseconds(1000)), ClockVerdict::kOffset);
  EXPECT_EQ(clock.check(SensorStreamId::kImu, 57.0, t1 + milliseconds(2000)), ClockVerdict::kReanchored);
  EXPECT_EQ(clock.reanchors(), 1u);
  EXPECT_EQ(clock.check(SensorStreamId::kGnss, 57.05, t1 + milliseconds(2050)), ClockVerdict::kAccepted);
  const auto c = clock.counters();
  EXPECT_EQ(c[static_cast<int>(SensorStreamId::kImu)].stale, 2u);
  EXPECT_EQ(c[static_cast<int>(SensorStreamId::kImu)].offset, 2u);
  EXPECT_EQ(c[static_cast<int>(SensorStreamId::kGnss)].offset, 2u);
  EXPECT_EQ(clock.check(SensorStreamId::kImu, std::nan(""), t1 + milliseconds(2100)), ClockVerdict::kOffset);
}

TEST(SensorClock, WrappedClocksGoToThePeriodNearestTheReference) {
  EXPECT_EQ(nearest_period_start_unix_s(10.0, 3600.0, 7200.0 + 5.0), 7200.0);
  EXPECT_EQ(nearest_period_start_unix_s(3599.0, 3600.0, 7200.0 + 5.0), 3600.0) << "just before the hour";
  EXPECT_EQ(nearest_period_start_unix_s(1.0, 86400.0, 86400.0 * 3 - 2.0), 86400.0 * 3) << "just after midnight";
}

ImuSample imu(double t) {
  ImuSample s;
  s.stamp_s = t;
  return s;
}

TimedSweep sweep(double t) {
  TimedSweep s;
  s.scan.stamp_s = t;
  return s;
}

TEST(InputQueue, TheNewestSweepWinsAndEveryMessageUpToItsEndComesInStampOrder) {
  InputQueue q(2, 100);
  for (double t : {0.0, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25}) q.push_aux(imu(t));
  GnssFix fix;
  fix.stamp_s = 0.2;  // ties with the IMU at 0.2: the IMU first (the dataset stream's kind order)
  q.push_aux(fix);
  WheelSpeed wheel;
  wheel.stamp_s = 0.03;
  q.push_aux(wheel);
  q.push_sweep(sweep(0.0));
  q.push_sweep(sweep(0.05));
  q.push_sweep(sweep(0.1));  // full: 0.0 goes
  EXPECT_EQ(q.sweep_depth(), 2u);
  TimedSweep taken;
  std::vector<AuxMessage> aux;
  ASSERT_TRUE(q.take(0.1, 0.0, taken, aux));
  EXPECT_EQ(taken.scan.stamp_s, 0.1);
  EXPECT_EQ(q.counters().sweeps_skipped, 2u);
  ASSERT_EQ(aux.size(), 9u);  // everything up to 0.1 + 0.1
  double last = -1.0;
  for (const AuxMessage& m : aux) {
    EXPECT_GE(aux_stamp(m), last);
    last = aux_stamp(m);
  }
  EXPECT_TRUE(std::holds_alternative<WheelSpeed>(aux[3]));
  EXPECT_TRUE(std::holds_alternative<ImuSample>(aux[7]));
  EXPECT_TRUE(std::holds_alternative<GnssFix>(aux[8]));
  EXPECT_EQ(q.aux_depth(), 1u);
  q.push_aux(imu(0.19));  // older than what was handed over: lost
  EXPECT_EQ(q.counters().aux_late, 1u);
  fix.stamp_s = 0.19;  // a late fix still goes, with the next sweep
  q.push_aux(fix);
  EXPECT_EQ(q.counters().gnss_late, 1u);
  q.push_sweep(sweep(0.2));
  ASSERT_TRUE(q.take(0.1, 0.0, taken, aux));
  ASSERT_EQ(aux.size(), 2u);
  EXPECT_TRUE(std::holds_alternative<GnssFix>(aux[0]));
  EXPECT_EQ(aux_stamp(aux[1]), 0.25);
  q.close();
  EXPECT_FALSE(q.take(0.1, 0.0, taken, aux));
}

TEST(InputQueue, BoundedAuxDropsTheOldest) {
  InputQueue q(1, 100);
  for (int i = 0; i < 150; ++i) q.push_aux(imu(i * 0.01));
  EXPECT_EQ(q.aux_depth(), 100u);
  EXPECT_EQ(q.counters().aux_dropped, 50u);
  std::vector<AuxMessage> aux;
  q.drain_aux(aux);
  ASSERT_EQ(aux.size(), 100u);
  EXPECT_DOUBLE_EQ(aux_stamp(aux.front()), 0.5);
}

// After the clock re-anchors on an earlier timeline, the new timeline's
// messages are not late: what waited is dropped and the bounds restart.
TEST(InputQueue, ANewTimelineDropsWhatWaitedAndRestartsTheLateBound) {
  InputQueue q(2, 100);
  for (double t : {10.0, 10.05, 10.1, 10.15}) q.push_aux(imu(t));
  q.push_sweep(sweep(10.0));
  TimedSweep taken;
  std::vector<AuxMessage> aux;
  ASSERT_TRUE(q.take(0.1, 0.0, taken, aux));  // delivered up to 10.1
  q.push_sweep(sweep(10.1));
  q.follow_timeline(0);  // the same timeline: nothing changes
  EXPECT_EQ(q.sweep_depth(), 1u);
  q.follow_timeline(1);
  EXPECT_EQ(q.sweep_depth(), 0u);
  EXPECT_EQ(q.aux_depth(), 0u) << "10.15 was of the old timeline";
  EXPECT_EQ(q.counters().sweeps_skipped, 1u);
  q.push_aux(imu(1.0));
  q.push_aux(imu(1.05));
  EXPECT_EQ(q.counters().aux_late, 0u) << "the new timeline's IMU is not late";
  q.push_sweep(sweep(0.95));
  ASSERT_TRUE(q.take(0.1, 0.0, taken, aux));
  EXPECT_EQ(taken.scan.stamp_s, 0.95);
  ASSERT_EQ(aux.size(), 2u);
  EXPECT_EQ(aux_stamp(aux[1]), 1.05);
}

TEST(NmeaFixAssembler, GgaAndHeadingOfABurstMakeOneFix) {
  NmeaFixSettings settings;
  settings.epoch_unix_s = 1700000000.0;  // 2023-11-14 22:13:20 UTC
  settings.hdop_to_std_m = 2.0;
  settings.heading_std_rad = 0.02;
  NmeaFixAssembler a(settings);
  sensors::NmeaGga gga;
  gga.time.hour = 22;
  gga.time.minute = 13;
  gga.time.second = 21.5;
  gga.quality = 1;
  gga.has_position = true;
  gga.lat_deg = 31.0;
  gga.lon_deg = 121.0;
  gga.hdop = 0.8;
  gga.altitude_msl_m = 10.0;
  gga.geoid_separation_m = 2.0;
  std::vector<GnssFix> done;
  for (const std::string& text : {sensors::format_nmea_gga(gga), sensors::format_nmea_hdt(0.0)}) {
    auto m = sensors::parse_nmea_sentence(text);
    ASSERT_TRUE(m.ok()) << m.status();
    a.add(*m, 1.0, done);
  }
  EXPECT_TRUE(done.empty());
  auto fix = a.end_burst();
  ASSERT_TRUE(fix.has_value());
  EXPECT_NEAR(fix->stamp_s, 1.5, 1e-6);
  EXPECT_NEAR(fix->alt_m, 12.0, 1e-9);
  EXPECT_NEAR(fix->position_std_m, 1.6, 1e-9);
  EXPECT_TRUE(fix->heading_valid);
  EXPECT_NEAR(fix->heading_rad, M_PI / 2, 1e-9) << "north is ENU yaw +90 deg";
  EXPECT_EQ(fix->heading_std_rad, 0.02);
  EXPECT_FALSE(a.end_burst().has_value()) << "one burst, one fix";
  // Two fixes in one burst (a serial read): the second GGA hands the first over.
  a.add(gga, 1.0, done);
  a.add(sensors::NmeaHeading{90.0, true}, 1.0, done);
  gga.time.second = 21.7;
  a.add(gga, 1.0, done);
  ASSERT_EQ(done.size(), 1u);
  EXPECT_NEAR(done[0].stamp_s, 1.5, 1e-6);
  EXPECT_NEAR(done[0].heading_rad, 0.0, 1e-9) << "east";
  fix = a.end_burst();
  ASSERT_TRUE(fix.has_value());
  EXPECT_NEAR(fix->stamp_s, 1.7, 1e-6);
  EXPECT_FALSE(fix->heading_valid);
  gga.quality = 0;  // no fix
  a.add(gga, 1.0, done);
  EXPECT_FALSE(a.end_burst().has_value());
}

// A serial device is read like a file: every fix in it reaches the queue,
// the garbage and the bad checksum between them are counted.
TEST(NmeaReceiver, ReadsEveryFixOfADeviceAndCountsTheBadLines) {
  const std::string path = ::testing::TempDir() + "robot_nmea_device.txt";
  {
    std::ofstream out(path, std::ios::binary);
    sensors::NmeaGga gga;
    gga.quality = 1;
    gga.has_position = true;
    gga.lat_deg = 31.0;
    gga.lon_deg = 121.0;
    gga.hdop = 1.0;
    for (int i = 0; i < 5; ++i) {
      gga.time.second = 1.0 + 0.2 * i;
      out << sensors::format_nmea_gga(gga) << sensors::format_nmea_hdt(10.0 * i);
      if (i == 2) out << "line noise\r\n$GPHDT,12.000,T*00\r\n";
    }
  }
  NmeaFixSettings fixes;  // epoch 0: the time of day is the stamp on day 0
  const SteadyTime start = std::chrono::steady_clock::now();
  SensorClock clock(ClockSettings{1e6, 2.0}, start);
  InputQueue queue(2, 100);
  InputCounters counters;
  NmeaReceiver receiver(path, fixes, clock, queue, counters);
  ASSERT_TRUE(receiver.start().ok());
  for (int i = 0; i < 100 && counters.nmea_fixes.load() < 5; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  receiver.stop();
  EXPECT_EQ(counters.nmea_fixes.load(), 5u);
  std::vector<AuxMessage> aux;
  queue.drain_aux(aux);
  ASSERT_EQ(aux.size(), 5u);
  for (int i = 0; i < 5; ++i) {
    const GnssFix& f = std::get<GnssFix>(aux[i]);
    EXPECT_NEAR(f.stamp_s, 1.0 + 0.2 * i, 1e-6);
    EXPECT_TRUE(f.heading_valid);
  }
  EXPECT_EQ(receiver.counters().checksum_errors, 1u);
  EXPECT_GT(receiver.counters().garbage_bytes, 0u);
  std::remove(path.c_str());
}

}  // namespace
}  // namespace fleetmap::tools::robot
