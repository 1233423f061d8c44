// Autoware's divided point-cloud map (tools/autoware, docs/autoware.md):
// export -> the layout Autoware's loaders read (checked with yaml-cpp the way
// autoware_map_loader and autoware_map_projection_loader parse it) -> import
// gives back the map within the tile codec's 1 mm, for cells of one tile,
// of 2 x 2 tiles and of a quarter tile; LocalCartesianUTM input lands on
// the same points; bad directories are clear errors that write nothing.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include "mapserver/map_frame.hpp"
#include "mapserver/map_importer.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/pcd_writer.hpp"
#include "mapserver/store_tile_source.hpp"
#include "storage/open_store.hpp"
#include "tests/mapserver/io_test_util.hpp"
#include "tests/sim/cli_test_run.hpp"
#include "tools/autoware/autoware_export.hpp"
#include "tools/autoware/autoware_import.hpp"
#include "tools/autoware/autoware_layout.hpp"

namespace fleetmap::autoware {
namespace {

namespace fs = std::filesystem;
using fleetmap::testing::read_all;
using fleetmap::testing::ScratchDir;
using Point = std::array<double, 4>;

const GeoOrigin kOrigin{49.0110, 8.4237, 112.0};

std::shared_ptr<TileStore> open_db(const std::string& path) {
  auto store = open_store(path);
  EXPECT_TRUE(store.ok()) << store.status();
  return std::shared_ptr<TileStore>(std::move(store).value());
}

// A map over tiles on both sides of the origin: three street-corner patches.
std::vector<SourcePoint> survey_points() {
  std::vector<SourcePoint> all;
  for (auto [x0, y0, seed] : {std::tuple{-35.0, -25.0, 1u}, std::tuple{5.0, 3.0, 2u}, std::tuple{22.0, -41.0, 3u}}) {
    auto patch = fleetmap::testing::street_corner_points(3000, x0, y0, 30.0, seed);
    all.insert(all.end(), patch.begin(), patch.end());
  }
  return all;
}

class MemoryStream final : public PointStream {
 public:
  explicit MemoryStream(std::vector<SourcePoint> points) : points_(std::move(points)) {
    info_.format = "memory";
    info_.declared_points = points_.size();
    info_.has_intensity = true;
  }
  const PointStreamInfo& info() const override { return info_; }
  Result<std::size_t> read(SourcePoint* out, std::size_t capacity) override {
    const std::size_t n = std::min(capacity, points_.size() - done_);
    std::copy_n(points_.begin() + static_cast<std::ptrdiff_t>(done_), n, out);
    done_ += n;
    return n;
  }
  std::uint64_t bytes_consumed() const override { return 0; }

 private:
  std::vector<SourcePoint> points_;
  std::size_t done_ = 0;
  PointStreamInfo info_;
};

void make_map(TileStore& store, const std::string& map, const std::vector<SourcePoint>& points) {
  MemoryStream stream(points);
  fleetmap::ImportSettings s;
  s.map_name = map;
  s.origin = kOrigin;
  auto r = import_points(store, stream, s);
  ASSERT_TRUE(r.ok()) << r.status();
}

// Every point of a map, absolute in its frame, sorted.
std::vector<Point> map_points(const std::shared_ptr<TileStore>& store, const std::string& map) {
  auto source = StoreTileSource::open(store, map);
  EXPECT_TRUE(source.ok()) << source.status();
  if (!source.ok()) return {};
  auto keys = (*source)->keys_in(TileKeyRange{{-1000, -1000}, {1000, 1000}});
  EXPECT_TRUE(keys.ok());
  std::vector<Point> out;
  const double s = (*source)->map().tile_size_m;
  for (TileKey k : *keys) {
    auto tile = (*source)->fetch(k);
    EXPECT_TRUE(tile.ok()) << tile.status();
    for (const TilePoint& p : (*tile)->cloud.points) {
      out.push_back({k.ix * s + static_cast<double>(p.x_m), k.iy * s + static_cast<double>(p.y_m),
                     static_cast<double>(p.z_m), static_cast<double>(p.intensity)});
    }
  }
  std::sort(out.begin(), out.end());
  return out;
}

void expect_same_points(const std::vector<Point>& a, const std::vector<Point>& b, double tolerance_m) {
  ASSERT_EQ(a.size(), b.size());
  double worst = 0.0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    for (int d = 0; d < 3; ++d) worst = std::max(worst, std::abs(a[i][d] - b[i][d]));
    ASSERT_EQ(a[i][3], b[i][3]) << "intensity of point " << i;
  }
  EXPECT_LE(worst, tolerance_m);
}

// The metadata as autoware_map_loader reads it: floats for the resolutions,
// int pairs for every other key, each naming a file in the cell directory
// whose points lie in [x_min, x_min + x_resolution) x [y_min, ...).
void expect_autoware_layout(const fs::path& dir, double grid_m, double z_shift_m, std::size_t expected_points) {
  ASSERT_TRUE(fs::is_directory(dir / "pointcloud_map.pcd"));
  const YAML::Node meta = YAML::LoadFile((dir / "pointcloud_map_metadata.yaml").string());
  ASSERT_TRUE(meta.IsMap());
  EXPECT_EQ(meta["x_resolution"].as<float>(), grid_m);
  EXPECT_EQ(meta["y_resolution"].as<float>(), grid_m);
  std::size_t points = 0, files = 0;
  for (const auto& entry : meta) {
    const std::string key = entry.first.as<std::string>();
    if (key == "x_resolution" || key == "y_resolution") continue;
    ++files;
    const auto corner = entry.second.as<std::vector<int>>();  // throws unless two ints
    ASSERT_EQ(corner.size(), 2u) << key;
    EXPECT_EQ(corner[0] % static_cast<int>(grid_m), 0) << key;
    EXPECT_EQ(corner[1] % static_cast<int>(grid_m), 0) << key;
    auto reader = PcdStreamReader::open((dir / "pointcloud_map.pcd" / key).string());
    ASSERT_TRUE(reader.ok()) << key << ": " << reader.status();
    auto pts = read_all(**reader);
    ASSERT_TRUE(pts.ok()) << pts.status();
    EXPECT_FALSE(pts->empty()) << key << " is an empty cell";
    for (const SourcePoint& p : *pts) {
      ASSERT_GE(p.x, corner[0] - 5e-4) << key;
      ASSERT_LT(p.x, corner[0] + grid_m + 5e-4) << key;
      ASSERT_GE(p.y, corner[1] - 5e-4) << key;
      ASSERT_LT(p.y, corner[1] + grid_m + 5e-4) << key;
      ASSERT_GT(p.z, z_shift_m - 1.0) << "z from height 0: the origin's altitude added";
    }
    points += pts->size();
  }
  EXPECT_GT(files, 1u);
  EXPECT_EQ(points, expected_points);
  std::size_t pcd_files = 0;
  for (const auto& f : fs::directory_iterator(dir / "pointcloud_map.pcd")) pcd_files += f.path().extension() == ".pcd";
  EXPECT_EQ(pcd_files, files) << "every PCD is listed and no other";

  // map_projector_info.yaml as autoware_map_projection_loader reads it.
  const YAML::Node proj = YAML::LoadFile((dir / "map_projector_info.yaml").string());
  EXPECT_EQ(proj["projector_type"].as<std::string>(), "LocalCartesian");
  EXPECT_EQ(proj["vertical_datum"].as<std::string>(), "WGS84");
  EXPECT_NEAR(proj["map_origin"]["latitude"].as<double>(), kOrigin.lat_deg, 1e-10);
  EXPECT_NEAR(proj["map_origin"]["longitude"].as<double>(), kOrigin.lon_deg, 1e-10);
}

TEST(AutowareMap, RoundTripsWithinTheQuantizationForEveryGridKind) {
  ScratchDir dir;
  auto store = open_db(dir.file("map.db"));
  const auto input = survey_points();
  make_map(*store, "city", input);
  const auto original = map_points(store, "city");
  ASSERT_EQ(original.size(), input.size());

  for (int grid : {20, 40, 10}) {
    SCOPED_TRACE("grid " + std::to_string(grid));
    const fs::path out = dir.path() / ("aw" + std::to_string(grid));
    ExportSettings es;
    es.map_name = "city";
    es.grid_m = grid;
    auto exported = export_autoware(*store, out.string(), es);
    ASSERT_TRUE(exported.ok()) << exported.status();
    EXPECT_EQ(exported->points_written, input.size());
    EXPECT_FALSE(fs::exists(out.string() + ".partial"));
    expect_autoware_layout(out, grid, kOrigin.alt_m, input.size());

    auto back = open_db(dir.file("back" + std::to_string(grid) + ".db"));
    ImportSettings is;
    is.map_name = "city";
    auto imported = import_autoware(*back, out.string(), is);
    ASSERT_TRUE(imported.ok()) << imported.status();
    EXPECT_EQ(imported->projector_type, "LocalCartesian");
    auto info = back->map_info("city");
    ASSERT_TRUE(info.ok());
    EXPECT_EQ(info->origin.lat_deg, kOrigin.lat_deg);
    EXPECT_EQ(info->origin.lon_deg, kOrigin.lon_deg);
    EXPECT_EQ(info->origin.alt_m, kOrigin.alt_m);
    expect_same_points(original, map_points(back, "city"), 1e-3);
  }
}

TEST(AutowareMap, ExportsOnlyTheBox) {
  ScratchDir dir;
  auto store = open_db(dir.file("map.db"));
  make_map(*store, "city", survey_points());
  ExportSettings es;
  es.map_name = "city";
  es.box_m = Box2d{0.0, 0.0, 30.0, 30.0};
  auto exported = export_autoware(*store, dir.file("box"), es);
  ASSERT_TRUE(exported.ok()) << exported.status();
  std::size_t expected = 0;
  for (const Point& p : map_points(store, "city")) expected += es.box_m->contains(p[0], p[1]) ? 1 : 0;
  ASSERT_GT(expected, 0u);
  EXPECT_EQ(exported->points_written, expected);
  expect_autoware_layout(dir.path() / "box", 20, kOrigin.alt_m, expected);
}

// A LocalCartesianUTM map written by hand (UTM in the origin's zone, less the
// origin's easting and northing, F8) imports onto the points it was made from.
TEST(AutowareMap, ImportsLocalCartesianUtm) {
  ScratchDir dir;
  auto frame = MapFrame::create(kOrigin);
  ASSERT_TRUE(frame.ok());
  auto at_origin = frame->to_utm(Eigen::Vector3d::Zero());
  ASSERT_TRUE(at_origin.ok());
  const auto input = survey_points();
  std::map<std::pair<int, int>, std::vector<SourcePoint>> cells;
  for (const SourcePoint& p : input) {
    auto u = frame->to_utm(Eigen::Vector3d(p.x, p.y, p.z), at_origin->zone);
    ASSERT_TRUE(u.ok());
    SourcePoint q = p;
    q.x = u->easting_m - at_origin->easting_m;
    q.y = u->northing_m - at_origin->northing_m;
    q.z = u->alt_m;
    cells[{static_cast<int>(std::floor(q.x / 20.0)) * 20, static_cast<int>(std::floor(q.y / 20.0)) * 20}].push_back(q);
  }
  const fs::path aw = dir.path() / "utm";
  fs::create_directories(aw / "pointcloud_map.pcd");
  CellMetadata meta;
  for (const auto& [corner, pts] : cells) {
    const std::string name = std::to_string(corner.first) + "_" + std::to_string(corner.second) + ".pcd";
    PcdWriterSettings ws;
    ws.double_xyz = true;
    auto w = PcdWriter::create((aw / "pointcloud_map.pcd" / name).string(), ws);
    ASSERT_TRUE(w.ok()) << w.status();
    ASSERT_TRUE((*w)->write(pts.data(), pts.size()).ok());
    ASSERT_TRUE((*w)->finish().ok());
    meta.cells.push_back({name, static_cast<double>(corner.first), static_cast<double>(corner.second)});
  }
  auto text = metadata_yaml(meta);
  ASSERT_TRUE(text.ok()) << text.status();
  fleetmap::testing::write_text((aw / kMetadataFile).string(), *text);
  ProjectorInfo proj;
  proj.type = ProjectorType::kLocalCartesianUTM;
  proj.latitude_deg = kOrigin.lat_deg;
  proj.longitude_deg = kOrigin.lon_deg;
  proj.altitude_m = kOrigin.alt_m;
  fleetmap::testing::write_text((aw / kProjectorInfoFile).string(), projector_info_yaml(proj));

  auto store = open_db(dir.file("utm.db"));
  ImportSettings is;
  is.map_name = "city";
  auto imported = import_autoware(*store, aw.string(), is);
  ASSERT_TRUE(imported.ok()) << imported.status();
  auto reference = open_db(dir.file("ref.db"));
  make_map(*reference, "city", input);
  expect_same_points(map_points(reference, "city"), map_points(store, "city"), 1e-3);
}

class AutowareBadInput : public ::testing::Test {
 protected:
  void SetUp() override {
    store_ = open_db(dir_.file("map.db"));
    make_map(*store_, "city", survey_points());
    ExportSettings es;
    es.map_name = "city";
    auto exported = export_autoware(*store_, export_dir().string(), es);
    ASSERT_TRUE(exported.ok()) << exported.status();
  }
  fs::path export_dir() const { return dir_.path() / "aw"; }
  std::string metadata_path() const { return (export_dir() / kMetadataFile).string(); }

  // Import into a fresh store: the status, and no map may have been created.
  Status import_fresh() {
    auto target = open_db(dir_.file("target" + std::to_string(++imports_) + ".db"));
    ImportSettings is;
    is.map_name = "city";
    auto r = import_autoware(*target, export_dir().string(), is);
    EXPECT_FALSE(target->map_info("city").ok()) << "a failed import created the map";
    return r.ok() ? Status::Ok() : r.status();
  }

  ScratchDir dir_;
  std::shared_ptr<TileStore> store_;
  int imports_ = 0;
};

void expect_error(const Status& s, StatusCode code, const std::string& words) {
  EXPECT_EQ(s.code(), code) << s;
  EXPECT_NE(s.message().find(words), std::string::npos) << s;
}

TEST_F(AutowareBadInput, MissingYamlFiles) {
  fs::rename(export_dir() / kProjectorInfoFile, dir_.path() / "projector.yaml");
  expect_error(import_fresh(), StatusCode::kNotFound, "map_projector_info.yaml");
  fs::rename(dir_.path() / "projector.yaml", export_dir() / kProjectorInfoFile);
  fs::remove(metadata_path());
  expect_error(import_fresh(), StatusCode::kNotFound, "pointcloud_map_metadata.yaml");
}

TEST_F(AutowareBadInput, AListedPcdIsMissing) {
  const auto first = *fs::directory_iterator(export_dir() / kCellDirectory);
  const std::string name = first.path().filename().string();
  fs::remove(first.path());
  expect_error(import_fresh(), StatusCode::kNotFound, name);
}

TEST_F(AutowareBadInput, ResolutionsThatDoNotMatchTheFiles) {
  std::string text = fleetmap::testing::read_bytes(metadata_path());
  const auto at = text.find("x_resolution: 20.0");
  ASSERT_NE(at, std::string::npos) << text;
  text.replace(at, 18, "x_resolution: 10.0");
  fleetmap::testing::write_text(metadata_path(), text);
  expect_error(import_fresh(), StatusCode::kInvalidArgument, "outside its cell");
}

TEST_F(AutowareBadInput, MalformedMetadata) {
  const std::string original = fleetmap::testing::read_bytes(metadata_path());
  const std::vector<std::pair<std::string, std::string>> cases = {
      {original + "a.pcd: [3, 0]\n", "not on the grid"},
      {original + "../escape.pcd: [0, 0]\n", "not a bare PCD file name"},
      {original + "b.pcd: [0]\n", "two numbers"},
      {"x_resolution: 20.0\npointcloud_map_0_0.pcd: [0, 0]\n", "missing key 'y_resolution'"},
      {"x_resolution: -20.0\ny_resolution: 20.0\n", "must be in (0, 10000]"},
      {"x_resolution: [20\n", "not valid YAML"},
      {"- 1\n- 2\n", "expected a YAML mapping"},
  };
  for (const auto& [text, words] : cases) {
    SCOPED_TRACE(text);
    fleetmap::testing::write_text(metadata_path(), text);
    expect_error(import_fresh(), StatusCode::kInvalidArgument, words);
  }
}

TEST_F(AutowareBadInput, ProjectorsFleetmapDoesNotRead) {
  const std::string path = (export_dir() / kProjectorInfoFile).string();
  fleetmap::testing::write_text(path, "projector_type: MGRS\nvertical_datum: WGS84\nmgrs_grid: 54SUE\n");
  expect_error(import_fresh(), StatusCode::kUnimplemented, "MGRS");
  fleetmap::testing::write_text(path, "projector_type: Local\n");
  expect_error(import_fresh(), StatusCode::kFailedPrecondition, "--origin");
  fleetmap::testing::write_text(path, "projector_type: Mercator\n");
  expect_error(import_fresh(), StatusCode::kInvalidArgument, "unknown projector_type");
  fleetmap::testing::write_text(path, "projector_type: LocalCartesian\nvertical_datum: WGS84\n");
  expect_error(import_fresh(), StatusCode::kInvalidArgument, "map_origin");
}

TEST_F(AutowareBadInput, ExportRefusesAGridOffTheTilesAndAnExistingDirectory) {
  ExportSettings es;
  es.map_name = "city";
  es.grid_m = 15;
  expect_error(export_autoware(*store_, dir_.file("g15"), es).status(), StatusCode::kInvalidArgument,
               "multiple of the map's tile size");
  EXPECT_FALSE(fs::exists(dir_.file("g15")));
  EXPECT_FALSE(fs::exists(dir_.file("g15.partial")));
  es.grid_m = 20;
  expect_error(export_autoware(*store_, export_dir().string(), es).status(), StatusCode::kAlreadyExists,
               "exists already");
  es.map_name = "nowhere";
  EXPECT_EQ(export_autoware(*store_, dir_.file("none"), es).status().code(), StatusCode::kNotFound);

  // Beyond +-16384 m Autoware's float coordinates would round by more than 0.5 mm.
  SourcePoint far;
  far.x = 17000.0;
  make_map(*store_, "far", {far});
  es.map_name = "far";
  expect_error(export_autoware(*store_, dir_.file("far"), es).status(), StatusCode::kFailedPrecondition, "16384 m");
  EXPECT_FALSE(fs::exists(dir_.file("far")));
}

// The two commands as an operator runs them: JSON reports, and exit codes
// that tell a bad argument (2) from a failure (1).
TEST(AutowareCli, ExportThenImportAndTheirErrors) {
  const fs::path fleetmap = fs::path(FLEETMAP_BINARY_DIR) / "tools" / "fleetmap";
  if (!fs::exists(fleetmap)) GTEST_SKIP() << "fleetmap binary not built at " << fleetmap;
  using sim::testing::read_text;
  using sim::testing::run_command;
  ScratchDir dir;
  {
    auto store = open_db(dir.file("map.db"));
    make_map(*store, "city", survey_points());
  }
  const std::string fm = fleetmap.string();
  const std::string out = dir.file("aw"), log = dir.file("log.txt");
  ASSERT_EQ(run_command(fm + " export-autoware --db " + dir.file("map.db") + " --map city --out " + out +
                        " --grid 40 --json > " + log + " 2>&1"),
            0)
      << read_text(log);
  const std::string exported = read_text(log);
  EXPECT_NE(exported.find("\"grid_m\": 40"), std::string::npos) << exported;
  EXPECT_NE(exported.find("\"points\": 9000"), std::string::npos) << exported;
  ASSERT_EQ(run_command(fm + " import-autoware " + out + " --db " + dir.file("copy.db") + " --map city --json > " +
                        log + " 2>&1"),
            0)
      << read_text(log);
  EXPECT_NE(read_text(log).find("\"points_stored\": 9000"), std::string::npos) << read_text(log);

  EXPECT_EQ(run_command(fm + " export-autoware --db " + dir.file("map.db") + " --map city --out " + dir.file("g7") +
                        " --grid 7 > " + log + " 2>&1"),
            2);
  EXPECT_NE(read_text(log).find("INVALID_ARGUMENT"), std::string::npos) << read_text(log);
  fs::remove(fs::path(out) / kProjectorInfoFile);
  EXPECT_EQ(run_command(fm + " import-autoware " + out + " --db " + dir.file("none.db") + " > " + log + " 2>&1"), 1);
  EXPECT_NE(read_text(log).find("map_projector_info.yaml"), std::string::npos) << read_text(log);
  EXPECT_FALSE(fs::exists(dir.file("none.db"))) << "a failed import left the database it created";
}

}  // namespace
}  // namespace fleetmap::autoware
