// Shared by the tests that drive the fleetmap binary on a freshly simulated
// run (tests/repair/loam_localize_cli_test, tests/api/repair_server_cli_test):
// a shell command's exit code, a file's text, and a 14 s run in a small
// district (1 s standing, then about 17 m of driving) that simulates in
// seconds.
#pragma once

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap::sim::testing {

inline int run_command(const std::string& command) {
  const int rc = std::system(command.c_str());
  return rc == -1 ? -1 : WEXITSTATUS(rc);
}

inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline SimulationSettings short_cli_run(const std::string& out) {
  SimulationSettings s;
  s.out_dir = out;
  s.seed = 2;
  s.world_seed = 4;
  s.max_threads = 2;
  s.write_truth_scene = false;
  s.world.loop_blocks_x = 1;
  s.world.loop_blocks_y = 1;
  s.world.margin_blocks = 1;
  s.world.loop_length_m = 320.0;
  s.world.uniform_street_blocks = 1;
  s.trajectory.duration_s = 14.0;
  s.trajectory.start_dwell_s = 1.0;
  s.survey.sweep_spacing_m = 8.0;
  s.survey.voxel_m = 0.3;
  return s;
}

}  // namespace fleetmap::sim::testing
