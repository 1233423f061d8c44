// Whole files as bytes, for the bag tests that cut and damage copies of bags.
#pragma once

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

namespace fleetmap::rosbag::testing {

inline std::string read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline void write_bytes(const std::filesystem::path& p, const std::string& bytes) {
  std::ofstream(p, std::ios::binary | std::ios::trunc) << bytes;
}

}  // namespace fleetmap::rosbag::testing
