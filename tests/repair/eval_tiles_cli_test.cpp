// `fleetmap eval-tiles --baseline` on a short simulated run: the error inside
// the tiles is reported for the run and for the same run over the map
// before the damage, with their ratio; a baseline that cannot be read is an
// error. The trajectories are the ground truth with known errors added.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "tests/sim/cli_test_run.hpp"
#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap {
namespace {

namespace fs = std::filesystem;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";

using sim::testing::read_text;
using sim::testing::run_command;
using sim::testing::short_cli_run;

// The ground truth at 10 Hz, x moved by +-error_m alternately (sigma_h error_m).
void write_noisy_truth(const fs::path& truth_tum, double error_m, const fs::path& out) {
  std::ifstream in(truth_tum);
  std::ofstream o(out);
  std::string line;
  int n = 0;
  for (int i = 0; std::getline(in, line); ++i) {
    if (line.empty() || line[0] == '#' || i % 10 != 0) continue;
    std::istringstream s(line);
    double t, x, y, z, qx, qy, qz, qw;
    s >> t >> x >> y >> z >> qx >> qy >> qz >> qw;
    o.precision(9);
    o << t << " " << x + (n++ % 2 ? error_m : -error_m) << " " << y << " " << z << " " << qx << " " << qy << " " << qz
      << " " << qw << "\n";
  }
}

TEST(EvalTilesCli, ReportsTheErrorInsideTheTilesAgainstABaseline) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "eval_tiles_cli";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path dataset = dir / "run";
  auto sim = sim::run_simulation(short_cli_run(dataset.string()));
  ASSERT_TRUE(sim.ok()) << sim.status();
  write_noisy_truth(dataset / "ground_truth.tum", 0.04, dir / "repaired.tum");
  write_noisy_truth(dataset / "ground_truth.tum", 0.02, dir / "baseline.tum");
  // Every tile the run crosses is "inside".
  std::string tiles;
  for (int ix = -20; ix <= 20; ++ix) {
    for (int iy = -20; iy <= 20; ++iy)
      tiles += (tiles.empty() ? "" : ";") + std::to_string(ix) + "," + std::to_string(iy);
  }
  const std::string base = kFleetmap.string() + " eval-tiles --dataset " + dataset.string() + " --trajectory " +
                           (dir / "repaired.tum").string() + " --tiles '" + tiles + "' --skip-initial 0 --json";
  const fs::path out = dir / "tiles.json";
  ASSERT_EQ(run_command(base + " --baseline " + (dir / "baseline.tum").string() + " > " + out.string()), 0);
  const auto j = nlohmann::json::parse(read_text(out));
  ASSERT_GT(j["inside"]["poses"].get<int>(), 100);
  EXPECT_EQ(j["baseline"]["inside"]["poses"], j["inside"]["poses"]);
  EXPECT_NEAR(j["inside"]["sigma_h_m"].get<double>(), 0.04, 0.002);
  EXPECT_NEAR(j["baseline"]["inside"]["sigma_h_m"].get<double>(), 0.02, 0.001);
  EXPECT_NEAR(j["baseline_inside_ratio"].get<double>(), 2.0, 0.1);

  // Without --baseline nothing of it; an unreadable baseline is an error.
  ASSERT_EQ(run_command(base + " > " + out.string()), 0);
  EXPECT_FALSE(nlohmann::json::parse(read_text(out)).contains("baseline"));
  EXPECT_NE(run_command(base + " --baseline " + (dir / "missing.tum").string() + " > " + out.string() + " 2>&1"), 0);
}

}  // namespace
}  // namespace fleetmap
