// `fleetmap localize --method loam` end to end on a short simulated run: the
// command writes a trajectory that `fleetmap eval` scores (ATE and the drift
// figures), and refuses a missing dataset with a non-zero exit. Runs the
// real binary (FLEETMAP_BINARY_DIR/tools/fleetmap) on a dataset made here by
// the simulator library, small enough to take seconds.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/sim/cli_test_run.hpp"
#include "tools/sim/dataset_simulation.hpp"

namespace fleetmap {
namespace {

namespace fs = std::filesystem;

const fs::path kFleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";

fs::path scratch(const std::string& name) {
  const fs::path p = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "loam_cli" / name;
  fs::remove_all(p);
  fs::create_directories(p.parent_path());
  return p;
}

using sim::testing::read_text;
using sim::testing::run_command;
using sim::testing::short_cli_run;

TEST(LoamLocalizeCli, WritesATrajectoryThatEvalScores) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = scratch("run");
  auto sim = sim::run_simulation(short_cli_run(dir.string()));
  ASSERT_TRUE(sim.ok()) << sim.status();
  const fs::path trajectory = dir / "loam.csv";
  const fs::path summary = dir / "localize.json";
  // One thread: LOAM's parallel reductions change the last digits between
  // runs, and the still-diverging odometry (see the disabled long-run test)
  // turns that into a heading fit accepted in some runs and refused in others
  // (1 of 5 failed with two threads).
  ASSERT_EQ(run_command(kFleetmap.string() + " localize --dataset " + dir.string() + " --method loam --out " +
                        trajectory.string() + " --loam-heading-distance 8 --threads 1 --json > " + summary.string()),
            0)
      << read_text(summary);
  const auto run = nlohmann::json::parse(read_text(summary));
  EXPECT_EQ(run["method"], "loam");
  EXPECT_GT(run["outputs"].get<int>(), 100);
  EXPECT_EQ(run["input_errors"].get<int>(), 0);
  EXPECT_TRUE(run["loam"]["heading_aligned"].get<bool>());

  const fs::path report = dir / "eval.json";
  ASSERT_EQ(run_command(kFleetmap.string() + " eval --dataset " + dir.string() + " " + trajectory.string() +
                        " --json > " + report.string()),
            0)
      << read_text(report);
  const auto eval = nlohmann::json::parse(read_text(report));
  ASSERT_EQ(eval["trajectories"].size(), 1u);
  const auto& m = eval["trajectories"][0];
  EXPECT_EQ(m["name"], "loam");
  EXPECT_GT(m["samples"].get<int>(), 100);
  // No accuracy bound here: LoamOdometry loses yaw on simulated runs (see
  // loam_localizer_test's disabled reproducer); this checks the plumbing.
  EXPECT_TRUE(m.contains("ate_rmse_m"));
  ASSERT_TRUE(m.contains("drift"));
  EXPECT_EQ(m["drift"]["segments"].get<int>(), 0) << "a 17 m run has no 100 m segment";
  EXPECT_GT(m["path_length_m"].get<double>(), 10.0);
  EXPECT_TRUE(m["drift"].contains("endpoint_percent"));
}

TEST(LoamLocalizeCli, RefusesAMissingDataset) {
  if (!fs::exists(kFleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << kFleetmap;
  const fs::path dir = scratch("missing");
  EXPECT_NE(run_command(kFleetmap.string() + " localize --dataset " + dir.string() + " --method loam --out " +
                        (dir.parent_path() / "missing.csv").string() + " 2> /dev/null"),
            0);
}

}  // namespace
}  // namespace fleetmap
