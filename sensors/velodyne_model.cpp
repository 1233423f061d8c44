#include "sensors/velodyne_model.hpp"

#include <algorithm>
#include <cctype>
#include <numeric>
#include <string>

namespace fleetmap::sensors {

namespace {

// Ring = rank of the laser's elevation among the model's lasers.
void assign_rings(VelodyneModelSpec& s) {
  std::vector<int> order(static_cast<std::size_t>(s.lasers));
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(), [&](int a, int b) {
    return s.elevation_deg[static_cast<std::size_t>(a)] < s.elevation_deg[static_cast<std::size_t>(b)];
  });
  for (int r = 0; r < s.lasers; ++r)
    s.ring[static_cast<std::size_t>(order[static_cast<std::size_t>(r)])] = static_cast<std::uint16_t>(r);
}

VelodyneModelSpec make_vlp16() {
  VelodyneModelSpec s;
  s.model = VelodyneModel::kVlp16;
  s.name = "VLP-16";
  s.product_id = 0x22;
  s.lasers = 16;
  s.sequences_per_block = 2;
  s.distance_step_m = 0.002;
  s.sequence_period_us = 55.296;
  s.firing_interval_us = 2.304;
  s.lasers_per_firing = 1;
  // VLP-16 manual Table 9-1: laser ID 0..15 fire at -15, 1, -13, 3, ... 15 deg.
  for (int l = 0; l < 16; ++l) s.elevation_deg[static_cast<std::size_t>(l)] = (l % 2 == 0) ? -15.0 + l : l;
  assign_rings(s);
  return s;
}

VelodyneModelSpec make_vlp32c() {
  VelodyneModelSpec s;
  s.model = VelodyneModel::kVlp32c;
  s.name = "VLP-32C";
  s.product_id = 0x28;
  s.lasers = 32;
  s.sequences_per_block = 1;
  s.distance_step_m = 0.004;
  s.sequence_period_us = 55.296;
  s.firing_interval_us = 2.304;
  s.lasers_per_firing = 2;
  // VLP-32C manual Table 9-5 (elevation by laser ID) and Table 9-6 (azimuth offset by laser ID).
  static const double kElevation[32] = {-25.0,  -1.0,  -1.667, -15.639, -11.31, 0.0,   -0.667, -8.843,
                                        -7.254, 0.333, -0.333, -6.148,  -5.333, 1.333, 0.667,  -4.0,
                                        -4.667, 1.667, 1.0,    -3.667,  -3.333, 3.333, 2.333,  -2.667,
                                        -3.0,   7.0,   4.667,  -2.333,  -2.0,   15.0,  10.333, -1.333};
  static const double kAzimuthOffset[32] = {1.4,  -4.2, 1.4,  -1.4, 1.4,  -1.4, 4.2,  -1.4, 1.4,  -4.2, 1.4,
                                            -1.4, 4.2,  -1.4, 4.2,  -1.4, 1.4,  -4.2, 1.4,  -4.2, 4.2,  -1.4,
                                            1.4,  -1.4, 1.4,  -1.4, 1.4,  -4.2, 4.2,  -1.4, 1.4,  -1.4};
  for (std::size_t l = 0; l < 32; ++l) {
    s.elevation_deg[l] = kElevation[l];
    s.azimuth_offset_deg[l] = kAzimuthOffset[l];
  }
  assign_rings(s);
  return s;
}

VelodyneModelSpec make_hdl32e() {
  VelodyneModelSpec s;
  s.model = VelodyneModel::kHdl32e;
  s.name = "HDL-32E";
  s.product_id = 0x21;
  s.lasers = 32;
  s.sequences_per_block = 1;
  s.distance_step_m = 0.002;
  s.sequence_period_us = 46.08;
  s.firing_interval_us = 1.152;
  s.lasers_per_firing = 1;
  // HDL-32E manual, "Laser Firing Sequence": DSR 0..31 at -30.67, -9.33, -29.33, -8.00, ...
  static const double kElevation[32] = {-30.67, -9.33, -29.33, -8.00, -28.00, -6.66, -26.66, -5.33,
                                        -25.33, -4.00, -24.00, -2.67, -22.67, -1.33, -21.33, 0.00,
                                        -20.00, 1.33,  -18.67, 2.67,  -17.33, 4.00,  -16.00, 5.33,
                                        -14.67, 6.67,  -13.33, 8.00,  -12.00, 9.33,  -10.67, 10.67};
  for (std::size_t l = 0; l < 32; ++l) s.elevation_deg[l] = kElevation[l];
  assign_rings(s);
  return s;
}

std::string upper(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace

std::vector<double> VelodyneModelSpec::ring_elevations_deg() const {
  std::vector<double> e(elevation_deg.begin(), elevation_deg.begin() + lasers);
  std::sort(e.begin(), e.end());
  return e;
}

const VelodyneModelSpec& velodyne_spec(VelodyneModel model) {
  static const VelodyneModelSpec kVlp16 = make_vlp16();
  static const VelodyneModelSpec kVlp32c = make_vlp32c();
  static const VelodyneModelSpec kHdl32e = make_hdl32e();
  switch (model) {
    case VelodyneModel::kVlp32c: return kVlp32c;
    case VelodyneModel::kHdl32e: return kHdl32e;
    case VelodyneModel::kVlp16: break;
  }
  return kVlp16;
}

std::optional<VelodyneModel> velodyne_model_from_name(std::string_view name) {
  const std::string n = upper(name);
  if (n == "VLP-16" || n == "VLP16") return VelodyneModel::kVlp16;
  if (n == "VLP-32C" || n == "VLP32C") return VelodyneModel::kVlp32c;
  if (n == "HDL-32E" || n == "HDL32E") return VelodyneModel::kHdl32e;
  return std::nullopt;
}

std::optional<VelodyneModel> velodyne_model_from_product_id(std::uint8_t product_id) {
  for (VelodyneModel m : {VelodyneModel::kVlp16, VelodyneModel::kVlp32c, VelodyneModel::kHdl32e})
    if (velodyne_spec(m).product_id == product_id) return m;
  return std::nullopt;
}

double velodyne_firing_offset_us(const VelodyneModelSpec& spec, int block, int channel, bool dual) {
  // Dual return: the manuals' tables give blocks 2k and 2k+1 the time of firing k.
  const int firing_block = dual ? block / 2 : block;
  const int sequence = firing_block * spec.sequences_per_block + channel / spec.lasers;
  const int laser = channel % spec.lasers;
  const int firing = laser / spec.lasers_per_firing;
  double offset = spec.sequence_period_us * sequence + spec.firing_interval_us * firing;
  if (spec.model == VelodyneModel::kHdl32e) {
    // The timestamp is the packet's last firing (Appendix E: -542.592 µs for
    // 12 firings); a dual packet holds 6 firings.
    const int firings = dual ? kVelodyneBlocksPerPacket / 2 : kVelodyneBlocksPerPacket;
    offset -= spec.sequence_period_us * (firings - 1) + spec.firing_interval_us * (spec.lasers - 1);
  }
  return offset;
}

}  // namespace fleetmap::sensors
