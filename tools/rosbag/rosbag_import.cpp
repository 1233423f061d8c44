#include "tools/rosbag/rosbag_import.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "tools/dataset/dataset_writer.hpp"
#include "tools/dataset/kitti_reader.hpp"
#include "tools/dataset/partial_directory.hpp"
#include "tools/dataset/stamp_ns.hpp"
#include "tools/rosbag/bag_source.hpp"
#include "tools/rosbag/point_cloud_fields.hpp"
#include "tools/rosbag/ros_messages.hpp"
#include "tools/rosbag/rosbag_import_plan.hpp"

namespace fleetmap::rosbag {

namespace {

namespace fs = std::filesystem;
using namespace bag_import;  // NOLINT(google-build-using-namespace): the plan the survey made

// GNSS fixes are held to pair them with headings: a day at 20 Hz.
constexpr std::size_t kMaxGnssFixes = 2000000;
// The scan codec stores an elevation residual of at most 127 steps of 0.005 deg.
constexpr double kMaxElevationResidualDeg = 0.63;

struct HeadingSample {
  std::int64_t stamp_ns;
  double yaw_rad, std_rad;
};

double yaw_of(const Eigen::Quaterniond& q) {
  return std::atan2(2.0 * (q.w() * q.z() + q.x() * q.y()), 1.0 - 2.0 * (q.y() * q.y() + q.z() * q.z()));
}

class Converter {
 public:
  Converter(const Plan& plan, const RosbagImportOptions& options, dataset::DatasetWriter& writer,
            RosbagImportResult& result)
      : plan_(plan), options_(options), writer_(writer), r_(result) {}

  // The nearest double to the recorded instant, as the dataset's CSV files
  // (6 decimals) read back and as the simulator stamps.
  double seconds(std::int64_t ns) const { return dataset::seconds_from_ns(ns - plan_.zero_ns); }

  Status on_message(const BagMessage& m) {
    const BagInspection& in = plan_.inspection;
    const std::string& topic = m.topic->name;
    if (topic == in.lidar_topic) return lidar(m);
    if (topic == in.imu_topic) {
      FLEETMAP_ASSIGN_OR_RETURN(const Imu imu, decode_imu(m.data, wire_format(*m.topic)));
      ImuSample s;
      s.stamp_s = seconds(imu.header.stamp_ns);
      s.angular_velocity_radps = imu.angular_velocity;
      s.linear_acceleration_mps2 = imu.linear_acceleration;
      if (!(s.stamp_s > last_imu_s_)) return dropped();
      last_imu_s_ = s.stamp_s;
      ++r_.imu;
      return writer_.add(s);
    }
    if (topic == in.wheel_topic) {
      WheelSpeed w;
      if (m.topic->type == kOdometry) {
        FLEETMAP_ASSIGN_OR_RETURN(const Odometry o, decode_odometry(m.data, wire_format(*m.topic)));
        w.stamp_s = seconds(o.header.stamp_ns);
        w.speed_mps = o.linear_velocity.x();
      } else {
        FLEETMAP_ASSIGN_OR_RETURN(const TwistStamped t, decode_twist_stamped(m.data, wire_format(*m.topic)));
        w.stamp_s = seconds(t.header.stamp_ns);
        w.speed_mps = t.linear_velocity.x();
      }
      if (!(w.stamp_s > last_wheel_s_)) return dropped();
      last_wheel_s_ = w.stamp_s;
      ++r_.wheel;
      return writer_.add(w);
    }
    if (topic == in.gnss_topic) {
      FLEETMAP_ASSIGN_OR_RETURN(const NavSatFix f, decode_nav_sat_fix(m.data, wire_format(*m.topic)));
      if (f.status < 0 || !std::isfinite(f.latitude_deg + f.longitude_deg + f.altitude_m)) {
        ++r_.gnss_without_fix;
        return Status::Ok();
      }
      if (fixes_.size() >= kMaxGnssFixes)
        return ResourceExhausted("more than " + std::to_string(kMaxGnssFixes) + " GNSS fixes");
      fixes_.push_back(f);
      return Status::Ok();
    }
    if (topic == in.heading_topic) {
      if (headings_.size() >= kMaxGnssFixes)
        return ResourceExhausted("more than " + std::to_string(kMaxGnssFixes) + " headings");
      if (m.topic->type == kImu) {
        FLEETMAP_ASSIGN_OR_RETURN(const Imu h, decode_imu(m.data, wire_format(*m.topic)));
        const double var = h.orientation_covariance[8];
        headings_.push_back({h.header.stamp_ns, yaw_of(h.orientation), var > 0.0 ? std::sqrt(var) : 0.05});
      } else {
        FLEETMAP_ASSIGN_OR_RETURN(const QuaternionStamped h, decode_quaternion_stamped(m.data, wire_format(*m.topic)));
        headings_.push_back({h.header.stamp_ns, yaw_of(h.orientation), 0.05});
      }
    }
    return Status::Ok();
  }

  // GNSS last: each fix with the heading of the same instant (within 10 ms).
  Status finish_gnss() {
    std::sort(headings_.begin(), headings_.end(), [](const auto& a, const auto& b) { return a.stamp_ns < b.stamp_ns; });
    double last = -1e300;
    for (const NavSatFix& f : fixes_) {
      GnssFix g;
      g.stamp_s = seconds(f.header.stamp_ns);
      g.lat_deg = f.latitude_deg;
      g.lon_deg = f.longitude_deg;
      g.alt_m = f.altitude_m;
      const double var = 0.5 * (f.position_covariance[0] + f.position_covariance[4]);
      g.position_std_m = f.position_covariance_type != 0 && var > 0.0 ? std::sqrt(var) : 1.0;
      g.heading_valid = false;
      g.heading_rad = 0.0;
      g.heading_std_rad = GnssFix{}.heading_std_rad;
      auto it = std::lower_bound(headings_.begin(), headings_.end(), f.header.stamp_ns - 10000000,
                                 [](const HeadingSample& h, std::int64_t t) { return h.stamp_ns < t; });
      if (it != headings_.end() && std::llabs(it->stamp_ns - f.header.stamp_ns) <= 10000000) {
        g.heading_valid = true;
        g.heading_rad = it->yaw_rad;
        g.heading_std_rad = it->std_rad;
      }
      if (!(g.stamp_s > last)) {
        ++r_.out_of_order;
        continue;
      }
      last = g.stamp_s;
      FLEETMAP_RETURN_IF_ERROR(writer_.add(g));
      ++r_.gnss;
    }
    return Status::Ok();
  }

 private:
  Status dropped() {
    ++r_.out_of_order;
    return Status::Ok();
  }

  Status lidar(const BagMessage& m) {
    FLEETMAP_ASSIGN_OR_RETURN(const PointCloud2 cloud, decode_point_cloud2(m.data, wire_format(*m.topic)));
    FLEETMAP_ASSIGN_OR_RETURN(const CloudLayout layout, cloud_layout(cloud));
    const auto& elevations = plan_.metadata.lidar.elevations_deg;
    const double max_range = writer_.scan_quantization().max_range_m();
    const double period = plan_.metadata.lidar.sweep_period_s;
    scan_.points.clear();
    double min_time = 0.0;
    bool have_start = false;
    double start_azimuth = 0.0;
    for_each_point(cloud, layout, [&](const CloudPoint& p) {
      const double horizontal = std::hypot(p.x, p.y);
      const double range = std::hypot(horizontal, p.z);
      if (!std::isfinite(range) || range <= 0.0) return;  // no return
      const double elevation = std::atan2(p.z, horizontal) * kRadToDeg;
      int ring;
      if (plan_.ring_by_elevation) {
        ring = dataset::nearest_ring(plan_.metadata.lidar, elevation);
      } else {
        const auto it = plan_.ring_index.find(p.ring);
        if (it == plan_.ring_index.end()) {
          ++r_.dropped_points;
          return;
        }
        ring = it->second;
      }
      if (range >= max_range ||
          std::abs(elevation - elevations[static_cast<std::size_t>(ring)]) > kMaxElevationResidualDeg ||
          !std::isfinite(p.intensity + p.time_s)) {
        ++r_.dropped_points;
        return;
      }
      LidarPoint q;
      q.x_m = static_cast<float>(p.x);
      q.y_m = static_cast<float>(p.y);
      q.z_m = static_cast<float>(p.z);
      q.intensity = static_cast<float>(std::max(0.0, p.intensity));
      q.ring = static_cast<std::uint16_t>(ring);
      if (plan_.time_from_azimuth) {
        // As KITTI's reader: a Velodyne turns clockwise seen from above.
        const double azimuth = std::atan2(p.y, p.x);
        if (!have_start) {
          start_azimuth = azimuth;
          have_start = true;
        }
        double swept = std::fmod(start_azimuth - azimuth, 2.0 * kPi);
        if (swept < 0.0) swept += 2.0 * kPi;
        q.time_offset_s = static_cast<float>(swept / (2.0 * kPi) * period);
      } else {
        q.time_offset_s = static_cast<float>(p.time_s);
        min_time = std::min(min_time, p.time_s);
      }
      scan_.points.push_back(q);
    });
    // Velodyne's driver may stamp a sweep at its last packet (negative
    // times): fleetmap stamps it at its first point.
    scan_.stamp_s = seconds(cloud.header.stamp_ns) + min_time;
    if (min_time < 0.0) {
      for (auto& p : scan_.points)
        p.time_offset_s = static_cast<float>(static_cast<double>(p.time_offset_s) - min_time);
    }
    if (scan_.stamp_s < last_scan_s_ || scan_.stamp_s < 0.0) return dropped();
    last_scan_s_ = scan_.stamp_s;
    ++r_.scans;
    r_.points += scan_.points.size();
    return writer_.add(scan_);
  }

  const Plan& plan_;
  const RosbagImportOptions& options_;
  dataset::DatasetWriter& writer_;
  RosbagImportResult& r_;
  LidarScan scan_;
  std::vector<NavSatFix> fixes_;
  std::vector<HeadingSample> headings_;
  double last_imu_s_ = -1e300, last_wheel_s_ = -1e300, last_scan_s_ = -1e300;
};

}  // namespace

Result<BagInspection> inspect_bag(const std::string& bag, const RosbagImportOptions& options) {
  FLEETMAP_ASSIGN_OR_RETURN(Plan plan, make_plan(bag, options));
  return std::move(plan.inspection);
}

Result<RosbagImportResult> import_rosbag(const std::string& bag, const std::string& out_dir,
                                         const RosbagImportOptions& options) {
  std::error_code ec;
  if (out_dir.empty()) return InvalidArgument("no output directory");
  if (fs::exists(out_dir, ec) && !options.overwrite && !fs::is_empty(out_dir, ec)) {
    return FailedPrecondition(out_dir + " exists and is not empty (use --overwrite)");
  }
  FLEETMAP_ASSIGN_OR_RETURN(Plan plan, make_plan(bag, options));
  const std::string partial = out_dir + ".partial";
  fs::remove_all(partial, ec);
  dataset::PartialDirectory guard(partial);
  RosbagImportResult result;
  result.inspection = plan.inspection;
  {
    FLEETMAP_ASSIGN_OR_RETURN(dataset::DatasetWriter writer, dataset::DatasetWriter::create(partial, plan.metadata));
    Converter converter(plan, options, writer, result);
    BagCallbacks cb;
    cb.on_message = [&](const BagMessage& m) { return converter.on_message(m); };
    FLEETMAP_RETURN_IF_ERROR(read_bag(bag, cb));
    FLEETMAP_RETURN_IF_ERROR(converter.finish_gnss());
    double end_s = 0.0;
    for (const auto& t : plan.inspection.topics) {
      if (!t.role.empty() && t.role != "tf_static" && t.messages > 0) {
        end_s = std::max(end_s, t.last_s - static_cast<double>(plan.zero_ns) * 1e-9);
      }
    }
    writer.metadata().duration_s = end_s;
    result.duration_s = end_s;
    FLEETMAP_RETURN_IF_ERROR(writer.finish());
  }
  if (fs::exists(out_dir, ec)) fs::remove_all(out_dir, ec);
  fs::rename(partial, out_dir, ec);
  if (ec) return Unavailable("cannot rename " + partial + " to " + out_dir + ": " + ec.message());
  guard.release();
  return result;
}

}  // namespace fleetmap::rosbag
