// Settings files (tools/config/settings_file.hpp): the dump loads back to the
// same settings and the same text for every method and command, every key of
// the dump is read, a file's keys override the defaults, and every kind of
// bad file is refused with the key, its line and the allowed range.
#include "tools/config/settings_file.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "repair/repair_gate.hpp"
#include "tools/localize_settings.hpp"

namespace fleetmap::tools {
namespace {

namespace fs = std::filesystem;

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

fs::path scratch_dir() {
  const fs::path dir = fs::path(FLEETMAP_BINARY_DIR) / "test_scratch" / "settings_file" /
                       ::testing::UnitTest::GetInstance()->current_test_info()->name();
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

SettingsFile parse_ok(const std::string& text) {
  auto file = SettingsFile::parse(text, "<text>");
  EXPECT_TRUE(file.ok()) << file.status();
  return std::move(file).value();
}

// The error of applying `text` to the localize settings.
Status localize_error(const std::string& text) {
  auto file = SettingsFile::parse(text, "<text>");
  if (!file.ok()) return file.status();
  LocalizerSettings s = localizer_defaults(LocalizerMethod::kNdtPlusPlusWheel);
  return file->apply_to(s);
}

// Moves every field the schema names away from its value, so that a file
// that sets them all is seen to set each one.
class Perturber final : public SettingsVisitor {
 public:
  void table(const char*, const char*, const std::function<void()>& body) override { body(); }
  void number(const char*, double& value, const NumberRange&, const char*) override { value += 1.0; }
  void integer(const char*, std::int64_t& value, std::int64_t, std::int64_t, const char*) override { ++value; }
  void flag(const char*, bool& value, const char*) override { value = !value; }
  void text(const char*, std::string& value, const std::vector<std::string>& choices, const char*) override {
    for (const std::string& c : choices) {
      if (c != value) {
        value = c;
        return;
      }
    }
    value += "x";
  }
  void integer_list(const char*, std::vector<int>& value, int min, int, std::size_t, const char*) override {
    value.push_back(min);
  }
  void text_list(const char*, std::vector<std::string>& value, std::size_t, const char*) override {
    value.push_back("extra");
  }
};

std::vector<LocalizerMethod> file_methods() {
  return {LocalizerMethod::kGnss, LocalizerMethod::kImu, LocalizerMethod::kNdtPlus, LocalizerMethod::kNdtPlusPlus,
          LocalizerMethod::kNdtPlusPlusWheel};
}

TEST(SettingsFile, LocalizeDumpRoundTripsForEveryMethod) {
  for (LocalizerMethod m : file_methods()) {
    SCOPED_TRACE(method_name(m));
    const LocalizerSettings defaults = localizer_defaults(m);
    const std::string dump = dump_settings(defaults);
    EXPECT_NE(dump.find(std::string("method = \"") + method_name(m) + "\""), std::string::npos);

    // Loaded onto settings where every key differs, the dump gives back the
    // defaults: every key it prints is read.
    LocalizerSettings perturbed = defaults;
    Perturber p;
    visit_localize_settings(p, perturbed);
    ASSERT_NE(dump_settings(perturbed), dump);
    ASSERT_TRUE(parse_ok(dump).apply_to(perturbed).ok());
    EXPECT_EQ(dump_settings(perturbed), dump);
    // What the file does not hold stays as it was.
    EXPECT_TRUE(perturbed.T_base_lidar.isApprox(defaults.T_base_lidar));
    EXPECT_EQ(perturbed.ndt.num_threads, defaults.ndt.num_threads);

    LocalizerSettings again = defaults;
    ASSERT_TRUE(parse_ok(dump).apply_to(again).ok());
    EXPECT_EQ(dump_settings(again), dump);
    EXPECT_EQ(again.method, m);
    EXPECT_EQ(again.scan.leaf_size_m, defaults.scan.leaf_size_m);
    EXPECT_EQ(again.voxel.coarse_factors, defaults.voxel.coarse_factors);
    EXPECT_EQ(again.ukf.noise.gyro_noise_density, defaults.ukf.noise.gyro_noise_density);
  }
}

TEST(SettingsFile, RepairAndServeDumpsRoundTrip) {
  const RepairSettings repair;
  const std::string repair_dump = dump_settings(repair);
  for (const char* table :
       {"[repair.loam]", "[repair.loam.motion_prior]\nenabled = false", "[repair.fusion]", "[repair.graph]"}) {
    EXPECT_NE(repair_dump.find(table), std::string::npos) << table;
  }
  RepairSettings r;
  Perturber p;
  visit_repair_settings(p, r);
  ASSERT_NE(dump_settings(r), repair_dump);
  ASSERT_TRUE(parse_ok(repair_dump).apply_to(r).ok());
  EXPECT_EQ(dump_settings(r), repair_dump);

  const ServeOptions serve;
  const std::string serve_dump = dump_settings(serve);
  ServeOptions s;
  visit_serve_options(p, s);
  ASSERT_NE(dump_settings(s), serve_dump);
  ASSERT_TRUE(parse_ok(serve_dump).apply_to(s).ok());
  EXPECT_EQ(dump_settings(s), serve_dump);
}

TEST(SettingsFile, LoamDumpRoundTripsAndNamesItsMethod) {
  const LoamLocalizerSettings defaults;
  const std::string dump = dump_settings(defaults);
  EXPECT_NE(dump.find("[localize]\nmethod = \"loam\""), std::string::npos) << dump;
  EXPECT_NE(dump.find("[loam.odometry.features]"), std::string::npos);
  LoamLocalizerSettings perturbed = defaults;
  Perturber p;
  visit_loam_settings(p, perturbed);
  ASSERT_NE(dump_settings(perturbed), dump);
  const SettingsFile file = parse_ok(dump);
  EXPECT_EQ(file.localize_method(), "loam");
  ASSERT_TRUE(file.apply_to(perturbed).ok());
  EXPECT_EQ(dump_settings(perturbed), dump);
  // What the recording states is not in the file.
  perturbed.odometry.sweep_duration_s = 0.05;
  ASSERT_TRUE(file.apply_to(perturbed).ok());
  EXPECT_EQ(perturbed.odometry.sweep_duration_s, 0.05);
  // Rules across keys: the settings' own validate().
  LoamLocalizerSettings s;
  const Status st = parse_ok("[loam]\nimu_buffer_s = 0.01\n").apply_to(s);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("imu_buffer_s > sweep duration"), std::string::npos) << st;
  EXPECT_EQ(s.imu_buffer_s, defaults.imu_buffer_s);
}

TEST(SettingsFile, RobotDumpRoundTripsAndChecksItsQuaternions) {
  robot::RobotOptions options;
  options.rig_metadata.lidar_to_base.translation_m = {0.3, -0.1, 1.7};
  options.rig_metadata.lidar_to_base.rotation = Eigen::Quaterniond(0.9, 0.1, -0.2, 0.3).normalized();
  const LocalizerSettings localizer = localizer_defaults(LocalizerMethod::kNdtPlusPlus);
  const std::string dump = dump_settings(localizer, options, /*rig_table=*/true);
  EXPECT_NE(dump.find("[robot.sensors.lidar_to_base]"), std::string::npos);
  robot::RobotOptions perturbed = options;
  Perturber p;
  visit_robot_options(p, perturbed);
  LocalizerSettings loaded_localizer = localizer;
  ASSERT_NE(dump_settings(loaded_localizer, perturbed, true), dump);
  const SettingsFile file = parse_ok(dump);
  ASSERT_TRUE(file.apply_to(perturbed).ok());
  ASSERT_TRUE(file.apply_to(loaded_localizer).ok());
  EXPECT_EQ(dump_settings(loaded_localizer, perturbed, true), dump);
  EXPECT_EQ(perturbed.rig_metadata.lidar_to_base.rotation.coeffs(),
            options.rig_metadata.lidar_to_base.rotation.coeffs());
  // Without the rig's table, the rest still loads back.
  const std::string no_rig = dump_settings(localizer, options, /*rig_table=*/false);
  EXPECT_EQ(no_rig.find("\n[robot.sensors"), std::string::npos);
  EXPECT_NE(no_rig.find("[robot.realtime]"), std::string::npos);

  // Each component in range, together not a rotation.
  const auto bad = parse_ok("[robot.sensors.imu_to_base]\nqw = 0.5\n");
  robot::RobotOptions r;
  const Status st = bad.apply_to(r);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("robot.sensors.imu_to_base: (qx, qy, qz, qw) has norm 0.5"), std::string::npos) << st;
  EXPECT_EQ(r.rig_metadata.imu_to_base.rotation.w(), 1.0) << "a refused file changes nothing";
}

TEST(SettingsFile, NumbersKeepEveryDigit) {
  LocalizerSettings s;
  s.ukf.noise.gyro_noise_density = 0.1 + 0.2;  // not a short decimal
  s.ndt.translation_epsilon_m = 1e-300;
  s.window.load_radius_m = 1e300;
  s.window.unload_radius_m = 1e300;
  LocalizerSettings loaded;
  ASSERT_TRUE(parse_ok(dump_settings(s)).apply_to(loaded).ok());
  EXPECT_EQ(loaded.ukf.noise.gyro_noise_density, 0.1 + 0.2);
  EXPECT_EQ(loaded.ndt.translation_epsilon_m, 1e-300);
  EXPECT_EQ(loaded.window.load_radius_m, 1e300);
}

TEST(SettingsFile, FileOverridesTheDefaultsAndKeepsTheRest) {
  const SettingsFile file = parse_ok(
      "[localize]\nmethod = \"ndt+\"\nndt_covariance_scale = 20\n"
      "[localize.scan]\nleaf_size_m = 0.8\ndeskew = false\n"
      "[localize.voxel]\ncoarse_factors = [4]\n"
      "[localize.ndt]\nneighbours = \"twenty_seven\"\n");
  EXPECT_EQ(file.localize_method(), "ndt+");
  LocalizerSettings s = localizer_defaults(LocalizerMethod::kNdtPlusPlus);
  ASSERT_TRUE(file.apply_to(s).ok());
  EXPECT_EQ(s.method, LocalizerMethod::kNdtPlus);
  EXPECT_EQ(s.ndt_covariance_scale, 20.0);  // an integer is taken for a number
  EXPECT_EQ(s.scan.leaf_size_m, 0.8);
  EXPECT_FALSE(s.scan.deskew);
  EXPECT_EQ(s.voxel.coarse_factors, std::vector<int>{4});
  EXPECT_EQ(s.ndt.neighbours, NdtNeighbours::kTwentySeven);
  const LocalizerSettings defaults;
  EXPECT_EQ(s.scan.max_range_m, defaults.scan.max_range_m);
  EXPECT_EQ(s.ukf.alpha, defaults.ukf.alpha);

  ServeOptions serve;
  ASSERT_TRUE(parse_ok("[serve]\nthreads = 8\nopen_maps = [\"a\", \"b\"]\n").apply_to(serve).ok());
  EXPECT_EQ(serve.threads, 8u);
  EXPECT_EQ(serve.open_maps, (std::vector<std::string>{"a", "b"}));
  RepairSettings repair;
  ASSERT_TRUE(
      parse_ok("[repair]\npose_source = \"localizer\"\n[repair.gate]\nmin_tile_points = 50\n").apply_to(repair).ok());
  EXPECT_EQ(repair.rebuild.pose_source, RepairPoseSource::kLocalizer);
  EXPECT_EQ(repair.gate.min_tile_points, 50u);
}

// The repair gate's completeness rule and the fusion's support cells are in
// the file: the dump prints them, and a value from the file decides the
// gate's verdict on a tile that passes every other rule.
TEST(SettingsFile, RepairCompletenessSettingsReachTheGate) {
  const std::string dump = dump_settings(RepairSettings{});
  for (const char* key : {"support_cell_m = 0.4", "completeness_voxel_m = 0.4", "completeness_min_sweeps = 2",
                          "completeness_min_view_points = 20", "max_unsupported_fraction = 0.1"}) {
    EXPECT_NE(dump.find(key), std::string::npos) << key;
  }
  RepairSettings repair;
  ASSERT_TRUE(parse_ok("[repair.fusion]\nsupport_cell_m = 0.8\n"
                       "[repair.validation]\ncompleteness_voxel_m = 0.5\ncompleteness_min_sweeps = 3\n"
                       "completeness_min_view_points = 40\n"
                       "[repair.gate]\nmax_unsupported_fraction = 0.3\n")
                  .apply_to(repair)
                  .ok());
  EXPECT_EQ(repair.rebuild.fusion.support_cell_m, 0.8);
  EXPECT_EQ(repair.validation.completeness_voxel_m, 0.5);
  EXPECT_EQ(repair.validation.completeness_min_sweeps, 3u);
  EXPECT_EQ(repair.validation.completeness_min_view_points, 40u);
  EXPECT_EQ(repair.gate.max_unsupported_fraction, 0.3);

  // A tile that passes every rule but leaves a fifth of its held-out points
  // without map near: refused by the default gate, published by the file's.
  HeldOutFigures heldout;
  heldout.sweeps = heldout.converged = 10;
  TileValidation tile;
  tile.points = 5000;
  tile.rebuilt_fit = {1000, 950};
  tile.neighbour_fit = {1000, 950};
  tile.completeness.points = 1000;
  tile.completeness.unsupported = 200;
  tile.seam_points = 100;
  const GateDecision by_default = judge_repair(heldout, tile, RepairSettings{}.gate);
  EXPECT_FALSE(by_default.publish);
  ASSERT_EQ(by_default.reasons.size(), 1u);
  EXPECT_NE(by_default.reasons[0].find("no map near"), std::string::npos) << by_default.reasons[0];
  EXPECT_TRUE(judge_repair(heldout, tile, repair.gate).publish);

  // Its range is checked like every key's.
  const auto file = SettingsFile::parse("[repair.gate]\nmax_unsupported_fraction = 1.5\n", "<text>");
  ASSERT_FALSE(file.ok());
  EXPECT_EQ(file.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(file.status().message().find("repair.gate.max_unsupported_fraction"), std::string::npos) << file.status();
}

TEST(SettingsFile, OneFileServesEveryCommandAndChecksTheOthersTables) {
  const std::string text = "[localize.scan]\nleaf_size_m = 0.8\n[serve]\nthreads = 8\n";
  ServeOptions serve;
  ASSERT_TRUE(parse_ok(text).apply_to(serve).ok());
  EXPECT_EQ(serve.threads, 8u);
  // A bad key in another command's table is still an error, found as the
  // file is read (before any command's work).
  const auto bad = SettingsFile::parse("[localize.scan]\nleaf_size_m = -1\n", "<text>");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("localize.scan.leaf_size_m"), std::string::npos) << bad.status();
}

TEST(SettingsFile, UnknownKeysAndTablesNameTheKeyAndLine) {
  const Status st = localize_error(
      "[localize]\nmethod = \"ndt++\"\n\n[localize.ukf]\nalphaa = 1.0\n[localize.nope]\nx = 1\n[other]\n");
  ASSERT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("<text>:5: unknown key 'localize.ukf.alphaa'"), std::string::npos) << st;
  EXPECT_NE(st.message().find("<text>:6: unknown table [localize.nope]"), std::string::npos) << st;
  EXPECT_NE(st.message().find("<text>:8: unknown table [other]"), std::string::npos) << st;
  // Every error, in the file's order.
  EXPECT_LT(st.message().find("<text>:5:"), st.message().find("<text>:6:"));
  const Status mixed = localize_error("[localize.scan]\nleaf_sise_m = 0.5\n[localize.ukf]\nalpha = nan\n");
  EXPECT_LT(mixed.message().find("<text>:2: unknown key"), mixed.message().find("<text>:4: localize.ukf.alpha"))
      << mixed;
  // A quoted key with dots is one key, not a path into the tables.
  const Status dotted = localize_error("\"localize.scan\" = 1\n[localize]\n\"scan.leaf_size_m\" = 0.5\n");
  EXPECT_NE(dotted.message().find("<text>:1: unknown key 'localize.scan'"), std::string::npos) << dotted;
  EXPECT_NE(dotted.message().find("<text>:3: unknown key 'localize.scan.leaf_size_m'"), std::string::npos) << dotted;
  // A settings key at the top, outside its command's table.
  const Status top = localize_error("leaf_size_m = 0.6\n");
  EXPECT_NE(top.message().find("<text>:1: unknown key 'leaf_size_m'"), std::string::npos) << top;
}

TEST(SettingsFile, WrongTypesAreRefused) {
  Status st = localize_error("[localize.scan]\n\nleaf_size_m = \"0.6\"\n");
  ASSERT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("<text>:3: localize.scan.leaf_size_m: expected a number, got a string"),
            std::string::npos)
      << st;
  st = localize_error("[localize]\nlost_after_scans = 2.5\n");
  EXPECT_NE(st.message().find("localize.lost_after_scans: expected an integer, got a float"), std::string::npos) << st;
  st = localize_error("[localize.scan]\ndeskew = 1\n");
  EXPECT_NE(st.message().find("localize.scan.deskew: expected true or false, got an integer"), std::string::npos) << st;
  st = localize_error("[localize]\nukf = 3\n");
  EXPECT_NE(st.message().find("'localize.ukf' must be a table, got an integer"), std::string::npos) << st;
  st = localize_error("[localize.voxel]\ncoarse_factors = [5, \"2\"]\n");
  EXPECT_NE(st.message().find("localize.voxel.coarse_factors: expected an array of integers"), std::string::npos) << st;
  st = localize_error("[localize]\nmethod = \"ndt+++\"\n");
  EXPECT_NE(st.message().find("localize.method = \"ndt+++\" is not one of gnss, imu, ndt+, ndt++, ndt++w, loam"),
            std::string::npos)
      << st;
}

TEST(SettingsFile, NonFiniteAndOutOfRangeValuesNameTheRange) {
  Status st = localize_error("[localize.ukf]\nalpha = nan\n");
  ASSERT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("<text>:2: localize.ukf.alpha = nan is not a finite number (allowed: > 0)"),
            std::string::npos)
      << st;
  st = localize_error("[localize.window]\nmin_validity = inf\n");
  EXPECT_NE(st.message().find("localize.window.min_validity = inf is not a finite number (allowed: [0, 1])"),
            std::string::npos)
      << st;
  st = localize_error("[localize.scan]\nleaf_size_m = -0.5\n");
  EXPECT_NE(st.message().find("localize.scan.leaf_size_m = -0.5 is out of range (allowed: > 0)"), std::string::npos)
      << st;
  st = localize_error("[localize.ndt]\nmax_iterations = 0\n");
  EXPECT_NE(st.message().find("localize.ndt.max_iterations = 0 is out of range (allowed: [1, 100000])"),
            std::string::npos)
      << st;
  st = localize_error("[localize.voxel]\ncoarse_factors = [5, 1]\n");
  EXPECT_NE(st.message().find("localize.voxel.coarse_factors holds 1, out of range (allowed: [2, 64])"),
            std::string::npos)
      << st;
  // Each value in range, but not together: the struct's own validate().
  st = localize_error("[localize.window]\nload_radius_m = 200\nunload_radius_m = 150\n");
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("<text>: map window"), std::string::npos) << st;
  // Nothing applied from a file whose keys do not hold together.
  LocalizerSettings s;
  EXPECT_FALSE(
      parse_ok("[localize.scan]\nleaf_size_m = 0.9\n[localize.window]\nload_radius_m = 200\n").apply_to(s).ok());
  EXPECT_EQ(s.scan.leaf_size_m, LocalizerSettings{}.scan.leaf_size_m);
}

TEST(SettingsFile, TruncatedFileIsASyntaxErrorWithItsLine) {
  const std::string dump = dump_settings(localizer_defaults(LocalizerMethod::kNdtPlusPlusWheel));
  const std::size_t cut = dump.find("[localize.scan]") + std::string("[localize.sc").size();
  const std::string truncated = dump.substr(0, cut);
  const int line = static_cast<int>(std::count(truncated.begin(), truncated.end(), '\n')) + 1;
  const auto file = SettingsFile::parse(truncated, "<text>");
  ASSERT_FALSE(file.ok());
  EXPECT_EQ(file.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(file.status().message().find("<text>:" + std::to_string(line) + ":"), std::string::npos) << file.status();
  EXPECT_NE(file.status().message().find("not valid TOML"), std::string::npos) << file.status();
  // A value cut short is one as well.
  EXPECT_FALSE(SettingsFile::parse("[localize.scan]\nleaf_size_m = \n", "<text>").ok());
  EXPECT_FALSE(SettingsFile::parse("[localize.scan]\nleaf_size_m = 0.6\nleaf_size_m = 0.7\n", "<text>").ok());
}

TEST(SettingsFile, MissingOversizedAndNonRegularFilesAreRefused) {
  const fs::path dir = scratch_dir();
  auto missing = SettingsFile::read((dir / "nope.toml").string());
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("nope.toml"), std::string::npos);

  const fs::path big = dir / "big.toml";
  {
    std::ofstream out(big);
    const std::string comment = "# " + std::string(1021, 'x') + "\n";  // 1 KiB a line
    for (int i = 0; i < 1024; ++i) out << comment;
    out << "\n";
  }
  ASSERT_EQ(fs::file_size(big), kMaxSettingsFileBytes + 1);
  auto oversized = SettingsFile::read(big.string());
  ASSERT_FALSE(oversized.ok());
  EXPECT_EQ(oversized.status().code(), StatusCode::kResourceExhausted);
  EXPECT_FALSE(SettingsFile::parse(std::string(kMaxSettingsFileBytes + 1, '\n'), "<text>").ok());

  EXPECT_EQ(SettingsFile::read(dir.string()).status().code(), StatusCode::kInvalidArgument);

  const fs::path good = dir / "good.toml";
  std::ofstream(good) << "[localize.scan]\nleaf_size_m = 0.7\n";
  auto file = SettingsFile::read(good.string());
  ASSERT_TRUE(file.ok()) << file.status();
  LocalizerSettings s;
  ASSERT_TRUE(file->apply_to(s).ok());
  EXPECT_EQ(s.scan.leaf_size_m, 0.7);
}

// The shipped example is what the dump prints today: it loads, and dumping
// what it loads gives it back unchanged.
TEST(SettingsFile, ShippedExampleIsTheCurrentDump) {
  const fs::path example = fs::path(FLEETMAP_SOURCE_DIR) / "examples" / "config" / "localize-ndt++w.toml";
  auto file = SettingsFile::read(example.string());
  ASSERT_TRUE(file.ok()) << file.status();
  LocalizerSettings s = localizer_defaults(LocalizerMethod::kNdtPlusPlus);
  ASSERT_TRUE(file->apply_to(s).ok());
  EXPECT_EQ(s.method, LocalizerMethod::kNdtPlusPlusWheel);
  EXPECT_EQ(dump_settings(s), read_text(example))
      << "regenerate it: fleetmap config dump --method ndt++w > examples/config/localize-ndt++w.toml";
  EXPECT_EQ(dump_settings(s), dump_settings(localizer_defaults(LocalizerMethod::kNdtPlusPlusWheel)));
}

}  // namespace
}  // namespace fleetmap::tools
