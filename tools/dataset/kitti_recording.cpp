#include "tools/dataset/kitti_recording.hpp"

#include <algorithm>
#include <cmath>

#include "mapserver/map_frame.hpp"
#include "tools/dataset/kitti_text.hpp"

namespace fleetmap::dataset {

namespace {

constexpr double kPi = 3.14159265358979323846;

// The 30 fields of an OXTS record, in file order (raw-data devkit, dataformat.txt).
namespace oxts {
constexpr int kFieldCount = 30;
constexpr int kLat = 0, kLon = 1, kAlt = 2, kRoll = 3, kPitch = 4, kYaw = 5;
constexpr int kVf = 8;
constexpr int kAx = 11, kAy = 12, kAz = 13;
constexpr int kWx = 17, kWy = 18, kWz = 19;
constexpr int kPosAccuracy = 23;
}  // namespace oxts

// The RT3003's data-sheet heading accuracy (0.1 deg, 1 sigma); OXTS records
// carry no per-sample heading accuracy.
constexpr double kOxtsHeadingStdRad = 0.1 * kPi / 180.0;

Extrinsic to_extrinsic(const Eigen::Isometry3d& T) {
  Extrinsic e;
  e.translation_m = T.translation();
  e.rotation = Eigen::Quaterniond(T.rotation()).normalized();
  return e;
}

PoseStamped to_pose(double stamp_s, const Eigen::Isometry3d& T) {
  PoseStamped p;
  p.stamp_s = stamp_s;
  p.position_m = T.translation();
  p.orientation = Eigen::Quaterniond(T.rotation()).normalized();
  return p;
}

Eigen::Isometry3d base_from_lidar(double lidar_height_m) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(0.0, 0.0, lidar_height_m);
  return T;
}

double wrap_angle(double a) { return std::atan2(std::sin(a), std::cos(a)); }

// Mean rate of a stamp sequence, or `fallback` when it has fewer than two.
template <typename Stamps>
double measured_rate_hz(const Stamps& stamps, double fallback) {
  if (stamps.size() < 2 || !(stamps.back() > stamps.front())) return fallback;
  return static_cast<double>(stamps.size() - 1) / (stamps.back() - stamps.front());
}

Status check_count(const std::string& times_path, std::size_t times, const std::string& what, std::size_t count) {
  if (times == count) return Status::Ok();
  return InvalidArgument(times_path + ": " + std::to_string(times) + " timestamps but " + what + " has " +
                         std::to_string(count));
}

DatasetMetadata kitti_metadata(const std::string& description, double sweep_period_s) {
  DatasetMetadata m;
  m.description = description;
  m.lidar = hdl64e_ring_model();
  m.lidar.sweep_period_s = sweep_period_s;
  m.rates.lidar_hz = 1.0 / sweep_period_s;
  m.scenario.simulated = false;
  return m;
}

}  // namespace

Result<KittiRecording> read_kitti_odometry(const std::string& sequence_dir, const KittiOdometryOptions& o) {
  if (!(o.sweep_period_s > 0.0)) return InvalidArgument("kitti: sweep period must be positive");
  KittiRecording rec;
  rec.source = sequence_dir;
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<std::string> bins,
                            kitti::list_files(sequence_dir + "/velodyne", ".bin"));
  const std::string times_path = sequence_dir + "/times.txt";
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<double> times, kitti::read_seconds(times_path));
  FLEETMAP_RETURN_IF_ERROR(check_count(times_path, times.size(), sequence_dir + "/velodyne/ (.bin scans)", bins.size()));
  const std::string calib_path = sequence_dir + "/calib.txt";
  FLEETMAP_ASSIGN_OR_RETURN(const auto calib, kitti::read_calibration(calib_path, {{"Tr", 12}}));
  const Eigen::Isometry3d T_cam_velo = kitti::isometry_from_3x4(calib.at("Tr"));

  std::string poses_path = o.poses_path;
  if (poses_path.empty()) {
    poses_path = sequence_dir + "/poses.txt";
    if (!kitti::is_regular_file(poses_path)) {
      std::string dir = sequence_dir;
      while (dir.size() > 1 && dir.back() == '/') dir.pop_back();
      const std::size_t slash = dir.find_last_of('/');
      const std::string name = slash == std::string::npos ? dir : dir.substr(slash + 1);
      poses_path = dir + "/../../poses/" + name + ".txt";
      if (!kitti::is_regular_file(poses_path)) poses_path.clear();
    }
  }

  // Time zero: one sweep before the first timestamp, so that every sweep's
  // first point (up to a period before its timestamp) has a stamp >= 0.
  const double t0 = times.empty() ? 0.0 : times.front() - o.sweep_period_s;
  rec.T_base_lidar = base_from_lidar(o.lidar_height_m);
  for (std::size_t i = 0; i < bins.size(); ++i) rec.scans.push_back({bins[i], times[i] - t0, false});

  if (!poses_path.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(const auto poses, kitti::read_number_rows(poses_path, 12));
    FLEETMAP_RETURN_IF_ERROR(check_count(times_path, times.size(), poses_path, poses.size()));
    // poses.txt holds T_cam0(0)_cam0(i). Base is rigidly attached to cam0:
    // T_base_cam = T_base_lidar * T_velo_cam, so
    // T_map_base(i) = T_base_cam * T_cam0(0)_cam0(i) * T_cam_base, which is
    // the identity at the first scan (the map frame is base's first pose).
    const Eigen::Isometry3d T_base_cam = rec.T_base_lidar * T_cam_velo.inverse();
    const Eigen::Isometry3d T_cam_base = T_base_cam.inverse();
    rec.ground_truth.reserve(poses.size());
    for (std::size_t i = 0; i < poses.size(); ++i) {
      rec.ground_truth.push_back(to_pose(times[i] - t0, T_base_cam * kitti::isometry_from_3x4(poses[i]) * T_cam_base));
    }
  }

  rec.metadata = kitti_metadata("KITTI odometry sequence " + sequence_dir +
                                    (poses_path.empty() ? " (no ground truth)" : ", ground truth from " + poses_path) +
                                    "; map frame = base at the first scan, WGS84 origin nominal",
                                o.sweep_period_s);
  rec.metadata.origin = o.origin;
  rec.metadata.lidar_to_base = to_extrinsic(rec.T_base_lidar);
  rec.metadata.imu_to_base = to_extrinsic(rec.T_base_lidar);  // no IMU: nominally at the lidar
  rec.metadata.rates.lidar_hz = measured_rate_hz(times, 1.0 / o.sweep_period_s);
  rec.metadata.rates.ground_truth_hz = rec.metadata.rates.lidar_hz;
  rec.metadata.duration_s = times.empty() ? 0.0 : times.back() - t0;
  return rec;
}

Result<KittiRecording> read_kitti_raw(const std::string& drive_dir, const KittiRawOptions& o) {
  if (!(o.sweep_period_s > 0.0)) return InvalidArgument("kitti: sweep period must be positive");
  KittiRecording rec;
  rec.source = drive_dir;

  // Velodyne.
  const std::string velo = drive_dir + "/velodyne_points";
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<std::string> bins, kitti::list_files(velo + "/data", ".bin"));
  const bool have_start = kitti::is_regular_file(velo + "/timestamps_start.txt");
  const std::string velo_times_path = velo + (have_start ? "/timestamps_start.txt" : "/timestamps.txt");
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<kitti::WallTime> velo_times, kitti::read_wall_times(velo_times_path));
  FLEETMAP_RETURN_IF_ERROR(check_count(velo_times_path, velo_times.size(), velo + "/data/ (.bin scans)", bins.size()));

  // OXTS: one record of 30 numbers per file.
  const std::string oxts_dir = drive_dir + "/oxts";
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<std::string> records, kitti::list_files(oxts_dir + "/data", ".txt"));
  const std::string oxts_times_path = oxts_dir + "/timestamps.txt";
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<kitti::WallTime> oxts_times, kitti::read_wall_times(oxts_times_path));
  FLEETMAP_RETURN_IF_ERROR(check_count(oxts_times_path, oxts_times.size(), oxts_dir + "/data/ (.txt records)", records.size()));
  if (records.empty()) return InvalidArgument(oxts_dir + "/data: no OXTS records (needed for the map frame's origin)");
  std::vector<std::vector<double>> oxts(records.size());
  for (std::size_t i = 0; i < records.size(); ++i) {
    FLEETMAP_ASSIGN_OR_RETURN(auto rows, kitti::read_number_rows(records[i], oxts::kFieldCount));
    if (rows.size() != 1) {
      return InvalidArgument(records[i] + ": expected one OXTS record, found " + std::to_string(rows.size()) + " lines");
    }
    oxts[i] = std::move(rows[0]);
  }

  // Calibration: p_velo = R p_imu + T.
  std::vector<std::string> calib_candidates;
  if (!o.calib_dir.empty()) {
    calib_candidates.push_back(o.calib_dir + "/calib_imu_to_velo.txt");
  } else {
    calib_candidates = {drive_dir + "/calib_imu_to_velo.txt", drive_dir + "/../calib_imu_to_velo.txt"};
  }
  std::string calib_path;
  for (const auto& c : calib_candidates) {
    if (kitti::is_regular_file(c)) {
      calib_path = c;
      break;
    }
  }
  if (calib_path.empty()) {
    std::string tried;
    for (const auto& c : calib_candidates) tried += (tried.empty() ? "" : ", ") + c;
    return NotFound("kitti raw: calib_imu_to_velo.txt not found (tried " + tried + ")");
  }
  FLEETMAP_ASSIGN_OR_RETURN(const auto calib, kitti::read_calibration(calib_path, {{"R", 9}, {"T", 3}}));
  const Eigen::Isometry3d T_velo_imu = kitti::isometry_from_r_t(calib.at("R"), calib.at("T"));
  rec.T_base_lidar = base_from_lidar(o.lidar_height_m);
  const Eigen::Isometry3d T_base_imu = rec.T_base_lidar * T_velo_imu;
  const Eigen::Isometry3d T_imu_base = T_base_imu.inverse();

  // Time zero: the earliest of the first OXTS record and the first sweep's
  // start (a forward-facing timestamp is up to one period after it).
  kitti::WallTime t0 = oxts_times.front();
  double sweep_lead_s = have_start ? 0.0 : o.sweep_period_s;
  if (!velo_times.empty() && velo_times.front().seconds_since(t0) - sweep_lead_s < 0.0) {
    t0 = velo_times.front();
  } else {
    sweep_lead_s = 0.0;
  }
  const auto stamp = [&](const kitti::WallTime& t) { return t.seconds_since(t0) + sweep_lead_s; };
  for (std::size_t i = 0; i < bins.size(); ++i) rec.scans.push_back({bins[i], stamp(velo_times[i]), have_start});

  const GeoOrigin origin{oxts[0][oxts::kLat], oxts[0][oxts::kLon], oxts[0][oxts::kAlt]};
  if (!validate_wgs84({origin.lat_deg, origin.lon_deg, origin.alt_m}).ok()) {
    return InvalidArgument(records[0] + ":1: latitude/longitude out of range");
  }
  FLEETMAP_ASSIGN_OR_RETURN(const MapFrame frame, MapFrame::create(origin));
  std::vector<double> oxts_stamps;
  oxts_stamps.reserve(oxts.size());
  for (std::size_t i = 0; i < oxts.size(); ++i) {
    const std::vector<double>& r = oxts[i];
    const double t = stamp(oxts_times[i]);
    oxts_stamps.push_back(t);
    const Wgs84 fix{r[oxts::kLat], r[oxts::kLon], r[oxts::kAlt]};
    if (!validate_wgs84(fix).ok()) {
      return InvalidArgument(records[i] + ":1: latitude/longitude out of range");
    }
    // The OXTS frame is the IMU frame (x forward, y left, z up); ax..az and
    // wx..wz are measured in it, so they are ImuSample's values as they are.
    ImuSample imu;
    imu.stamp_s = t;
    imu.angular_velocity_radps = Eigen::Vector3d(r[oxts::kWx], r[oxts::kWy], r[oxts::kWz]);
    imu.linear_acceleration_mps2 = Eigen::Vector3d(r[oxts::kAx], r[oxts::kAy], r[oxts::kAz]);
    rec.imu.push_back(imu);

    GnssFix g;
    g.stamp_s = t;
    g.lat_deg = fix.lat_deg;
    g.lon_deg = fix.lon_deg;
    g.alt_m = fix.alt_m;
    g.heading_rad = wrap_angle(r[oxts::kYaw]);  // KITTI yaw: 0 = east, counter-clockwise = ENU yaw
    g.heading_valid = true;
    g.position_std_m = r[oxts::kPosAccuracy] > 0.0 ? r[oxts::kPosAccuracy] : 1.0;
    g.heading_std_rad = kOxtsHeadingStdRad;
    rec.gnss.push_back(g);

    if (o.wheel_from_oxts_velocity) rec.wheel.push_back({t, r[oxts::kVf]});

    // Ground truth: the OXTS pose (R = Rz(yaw) Ry(pitch) Rx(roll), as the
    // devkit's convertOxtsToPose) placed in the ENU map frame, moved to base.
    Eigen::Isometry3d T_map_imu = Eigen::Isometry3d::Identity();
    T_map_imu.linear() = (Eigen::AngleAxisd(r[oxts::kYaw], Eigen::Vector3d::UnitZ()) *
                          Eigen::AngleAxisd(r[oxts::kPitch], Eigen::Vector3d::UnitY()) *
                          Eigen::AngleAxisd(r[oxts::kRoll], Eigen::Vector3d::UnitX()))
                             .toRotationMatrix();
    T_map_imu.translation() = frame.to_map(fix);
    rec.ground_truth.push_back(to_pose(t, T_map_imu * T_imu_base));
  }

  rec.metadata = kitti_metadata("KITTI raw drive " + drive_dir + "; GNSS, IMU and ground truth from OXTS; calibration " +
                                    calib_path,
                                o.sweep_period_s);
  rec.metadata.origin = origin;
  rec.metadata.start_unix_s = t0.unix_seconds() - sweep_lead_s;
  rec.metadata.lidar_to_base = to_extrinsic(rec.T_base_lidar);
  rec.metadata.imu_to_base = to_extrinsic(T_base_imu);
  std::vector<double> velo_stamps;
  for (const auto& s : rec.scans) velo_stamps.push_back(s.reference_s);
  rec.metadata.rates.lidar_hz = measured_rate_hz(velo_stamps, 1.0 / o.sweep_period_s);
  const double oxts_hz = measured_rate_hz(oxts_stamps, 100.0);
  rec.metadata.rates.imu_hz = oxts_hz;
  rec.metadata.rates.gnss_hz = oxts_hz;
  rec.metadata.rates.ground_truth_hz = oxts_hz;
  if (o.wheel_from_oxts_velocity) rec.metadata.rates.wheel_hz = oxts_hz;
  rec.metadata.noise["gnss"]["oxts_heading_std_rad"] = kOxtsHeadingStdRad;
  double end_s = oxts_stamps.back();
  if (!velo_stamps.empty()) end_s = std::max(end_s, velo_stamps.back() + (have_start ? o.sweep_period_s : 0.0));
  rec.metadata.duration_s = end_s;
  return rec;
}

Status read_kitti_recording_scan(const KittiRecording& rec, std::size_t index, LidarScan* out,
                                 std::size_t* dropped_points) {
  if (index >= rec.scans.size()) {
    return OutOfRange("kitti: scan " + std::to_string(index) + " of " + std::to_string(rec.scans.size()));
  }
  const KittiScanRef& ref = rec.scans[index];
  KittiScanOptions options;
  options.rings = rec.metadata.lidar;
  options.sweep_period_s = rec.metadata.lidar.sweep_period_s;
  FLEETMAP_ASSIGN_OR_RETURN(*out, read_kitti_bin(ref.path, options));
  double stamp_s = ref.reference_s;
  if (!ref.reference_is_start) {
    // The reference is when the sweep passed azimuth 0 (forward): the first
    // point was that much earlier, at the clockwise angle from it to forward.
    double lead = 0.5;  // an empty sweep: assume it was centred on forward
    if (!out->points.empty()) {
      const LidarPoint& p = out->points.front();
      double swept = std::fmod(std::atan2(static_cast<double>(p.y_m), static_cast<double>(p.x_m)), 2.0 * kPi);
      if (swept < 0.0) swept += 2.0 * kPi;
      lead = swept / (2.0 * kPi);
    }
    stamp_s -= lead * options.sweep_period_s;
  }
  // Filter after the stamp: the time offsets count from the first point read.
  const double min_elevation_deg = options.rings.elevations_deg.front() - kKittiElevationMarginDeg;
  const double max_elevation_deg = options.rings.elevations_deg.back() + kKittiElevationMarginDeg;
  const double max_range_m = options.rings.max_range_m;
  const std::size_t read = out->points.size();
  out->points.erase(std::remove_if(out->points.begin(), out->points.end(),
                                   [&](const LidarPoint& p) {
                                     const double x = static_cast<double>(p.x_m), y = static_cast<double>(p.y_m), z = static_cast<double>(p.z_m);
                                     const double horizontal = std::hypot(x, y);
                                     const double elevation_deg = std::atan2(z, horizontal) * 180.0 / kPi;
                                     return elevation_deg < min_elevation_deg || elevation_deg > max_elevation_deg ||
                                            std::hypot(horizontal, z) > max_range_m;
                                   }),
                    out->points.end());
  if (dropped_points != nullptr) *dropped_points = read - out->points.size();
  out->stamp_s = std::max(0.0, stamp_s);
  return Status::Ok();
}

}  // namespace fleetmap::dataset
