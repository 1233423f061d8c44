// ImuSampleGate: physical limits, single-sample spikes, and that a real step
// in the signal is taken after a few samples instead of being locked out.
#include "localizer/imu_sample_gate.hpp"

#include <gtest/gtest.h>

namespace fleetmap {
namespace {

ImuSample at_rest(double t) {
  ImuSample s;
  s.stamp_s = t;
  s.angular_velocity_radps = Eigen::Vector3d(0.001, -0.002, 0.01);
  s.linear_acceleration_mps2 = Eigen::Vector3d(0.1, -0.05, 9.81);
  return s;
}

TEST(ImuSampleGate, RefusesReadingsBeyondThePhysicalLimits) {
  ImuSampleGate gate;
  EXPECT_EQ(gate.check(at_rest(0.00)), ImuGateVerdict::kAccepted);
  ImuSample a = at_rest(0.01);
  a.linear_acceleration_mps2.x() = 1e6;
  EXPECT_EQ(gate.check(a), ImuGateVerdict::kBeyondLimits);
  ImuSample g = at_rest(0.02);
  g.angular_velocity_radps.z() = -100.0;
  EXPECT_EQ(gate.check(g), ImuGateVerdict::kBeyondLimits);
  EXPECT_EQ(gate.check(at_rest(0.03)), ImuGateVerdict::kAccepted);
  EXPECT_EQ(gate.counts().beyond_limits, 2u);
  EXPECT_EQ(gate.counts().accepted, 2u);
  EXPECT_EQ(gate.counts().rejected(), 2u);
}

TEST(ImuSampleGate, RefusesASingleSampleSpikeWithinTheLimits) {
  ImuSampleGate gate;
  EXPECT_EQ(gate.check(at_rest(0.00)), ImuGateVerdict::kAccepted);
  ImuSample spike = at_rest(0.01);
  spike.linear_acceleration_mps2.y() = 120.0;  // within 16 g, but 12 g in 10 ms
  EXPECT_EQ(gate.check(spike), ImuGateVerdict::kSpike);
  ImuSample turn = at_rest(0.02);
  turn.angular_velocity_radps.x() = 20.0;
  EXPECT_EQ(gate.check(turn), ImuGateVerdict::kSpike);
  EXPECT_EQ(gate.check(at_rest(0.03)), ImuGateVerdict::kAccepted);
  EXPECT_EQ(gate.counts().spikes, 2u);
  // Ordinary motion passes.
  ImuSample braking = at_rest(0.04);
  braking.linear_acceleration_mps2.x() = -6.0;
  braking.angular_velocity_radps.z() = 0.8;
  EXPECT_EQ(gate.check(braking), ImuGateVerdict::kAccepted);
}

TEST(ImuSampleGate, APersistentStepIsTakenAfterTheConfirmationSamples) {
  ImuGateSettings settings;
  settings.max_consecutive_spikes = 3;
  ImuSampleGate gate(settings);
  EXPECT_EQ(gate.check(at_rest(0.00)), ImuGateVerdict::kAccepted);
  auto stepped = [](double t) {
    ImuSample s = at_rest(t);
    s.linear_acceleration_mps2.z() = 80.0;
    return s;
  };
  EXPECT_EQ(gate.check(stepped(0.01)), ImuGateVerdict::kSpike);
  EXPECT_EQ(gate.check(stepped(0.02)), ImuGateVerdict::kSpike);
  EXPECT_EQ(gate.check(stepped(0.03)), ImuGateVerdict::kSpike);
  EXPECT_EQ(gate.check(stepped(0.04)), ImuGateVerdict::kAccepted);  // the new level
  EXPECT_EQ(gate.check(stepped(0.05)), ImuGateVerdict::kAccepted);
}

TEST(ImuSampleGate, AfterAGapTheNextSampleIsNotComparedWithAStaleOne) {
  ImuSampleGate gate;
  EXPECT_EQ(gate.check(at_rest(0.0)), ImuGateVerdict::kAccepted);
  ImuSample later = at_rest(1.0);
  later.angular_velocity_radps.z() = 8.0;
  EXPECT_EQ(gate.check(later), ImuGateVerdict::kAccepted);
}

TEST(ImuSampleGate, DisabledAcceptsEverythingAndBadSettingsAreRefused) {
  ImuGateSettings off;
  off.enabled = false;
  ImuSampleGate gate(off);
  ImuSample a = at_rest(0.0);
  a.linear_acceleration_mps2.x() = 1e6;
  EXPECT_EQ(gate.check(a), ImuGateVerdict::kAccepted);
  ImuGateSettings bad;
  bad.max_specific_force_mps2 = 0.0;
  EXPECT_EQ(bad.validate().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(ImuGateSettings{}.validate().ok());
}

}  // namespace
}  // namespace fleetmap
