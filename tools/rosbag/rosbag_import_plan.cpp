// The survey pass of `fleetmap rosbag import` (rosbag_import_plan.hpp).
#include "tools/rosbag/rosbag_import_plan.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "tools/dataset/kitti_reader.hpp"
#include "tools/dataset/stamp_ns.hpp"
#include "tools/rosbag/bag_source.hpp"
#include "tools/rosbag/point_cloud_fields.hpp"
#include "tools/rosbag/ros_messages.hpp"

namespace fleetmap::rosbag::bag_import {

WireFormat wire_format(const BagTopic& t) { return t.encoding == "ros1" ? WireFormat::kRos1 : WireFormat::kCdr; }

namespace {

using dataset::kNsPerS;

bool names_heading(const std::string& topic) {
  std::string lower = topic;
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
  return lower.find("heading") != std::string::npos;
}

std::string strip_slash(std::string frame) {
  while (!frame.empty() && frame.front() == '/') frame.erase(0, 1);
  return frame;
}

// The header stamp of any message type the importer knows (all but
// TFMessage start with a std_msgs/Header).
std::optional<std::int64_t> header_stamp(const std::string& type, std::string_view data, WireFormat format,
                                         std::string* frame) {
  if (type != kPointCloud2 && type != kImu && type != kNavSatFix && type != kOdometry && type != kTwistStamped &&
      type != kQuaternionStamped) {
    return std::nullopt;
  }
  const auto h = decode_header(data, format);
  if (!h.ok()) return std::nullopt;
  *frame = h->frame_id;
  return h->stamp_ns;
}

struct TopicSurvey {
  BagTopicInfo info;
  std::int64_t first_ns = INT64_MAX, last_ns = INT64_MIN;
  std::string frame_id;
};

struct RingStats {
  double sum_deg = 0.0;
  std::uint64_t count = 0;
};

struct Survey {
  std::map<std::string, TopicSurvey> topics;
  std::vector<std::string> order;  // topics in the order the bag declares them
  std::map<std::string, std::pair<std::string, Eigen::Isometry3d>> tf_parent;  // child -> (parent, T_parent_child)
  std::map<std::string, std::map<int, RingStats>> rings;                       // per cloud topic
  std::map<std::string, int> clouds_surveyed;
  std::map<std::string, CloudLayout> layouts;
  std::map<std::string, std::vector<std::string>> cloud_fields;
  std::map<std::string, double> min_point_time_s;  // per cloud topic, over the surveyed clouds
  std::map<std::string, std::uint64_t> points_surveyed;
  std::map<std::string, NavSatFix> first_fix;
};

Status run_survey(const std::string& bag, const RosbagImportOptions& options, Survey* s) {
  BagCallbacks cb;
  cb.on_topic = [&](const BagTopic& t) -> Status {
    TopicSurvey ts;
    ts.info.name = t.name;
    ts.info.type = t.type;
    s->topics.emplace(t.name, ts);
    s->order.push_back(t.name);
    if (t.encoding != "cdr" && t.encoding != "ros1" && !t.encoding.empty()) {
      return Unimplemented(bag + ": topic " + t.name + " is encoded as '" + t.encoding +
                           "'; only ROS 2 CDR and ROS 1 messages are supported");
    }
    return Status::Ok();
  };
  cb.on_message = [&](const BagMessage& m) -> Status {
    TopicSurvey& ts = s->topics.at(m.topic->name);
    ++ts.info.messages;
    const std::string& type = m.topic->type;
    std::string frame;
    std::int64_t stamp = static_cast<std::int64_t>(m.log_time_ns);
    if (const auto h = header_stamp(type, m.data, wire_format(*m.topic), &frame)) {
      stamp = *h;
      if (ts.frame_id.empty()) ts.frame_id = strip_slash(frame);
    }
    ts.first_ns = std::min(ts.first_ns, stamp);
    ts.last_ns = std::max(ts.last_ns, stamp);
    if (type == kTfMessage && m.topic->name == "/tf_static") {
      FLEETMAP_ASSIGN_OR_RETURN(const std::vector<Transform> tfs, decode_tf_message(m.data, wire_format(*m.topic)));
      for (const auto& t : tfs) {
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = t.rotation.normalized().toRotationMatrix();
        T.translation() = t.translation;
        s->tf_parent[strip_slash(t.child_frame_id)] = {strip_slash(t.header.frame_id), T};
      }
    } else if (type == kNavSatFix && s->first_fix.count(m.topic->name) == 0) {
      FLEETMAP_ASSIGN_OR_RETURN(const NavSatFix fix, decode_nav_sat_fix(m.data, wire_format(*m.topic)));
      if (fix.status >= 0) s->first_fix[m.topic->name] = fix;
    } else if (type == kPointCloud2 && s->clouds_surveyed[m.topic->name] < options.ring_survey_clouds) {
      ++s->clouds_surveyed[m.topic->name];
      FLEETMAP_ASSIGN_OR_RETURN(const PointCloud2 cloud, decode_point_cloud2(m.data, wire_format(*m.topic)));
      FLEETMAP_ASSIGN_OR_RETURN(const CloudLayout layout, cloud_layout(cloud));
      if (s->layouts.count(m.topic->name) == 0) {
        s->layouts[m.topic->name] = layout;
        for (const auto& f : cloud.fields) s->cloud_fields[m.topic->name].push_back(f.name);
      }
      auto& rings = s->rings[m.topic->name];
      double& min_time = s->min_point_time_s.emplace(m.topic->name, 0.0).first->second;
      std::uint64_t& surveyed = s->points_surveyed[m.topic->name];
      for_each_point(cloud, layout, [&](const CloudPoint& p) {
        const double horizontal = std::hypot(p.x, p.y);
        if (!std::isfinite(p.x + p.y + p.z) || horizontal + std::abs(p.z) <= 0.0) return;
        min_time = std::min(min_time, p.time_s);
        ++surveyed;
        if (p.ring < 0) return;
        RingStats& r = rings[p.ring];
        r.sum_deg += std::atan2(p.z, horizontal) * kRadToDeg;
        ++r.count;
      });
    }
    return Status::Ok();
  };
  return read_bag(bag, cb);
}

std::string pick(const Survey& s, const std::string& given, const std::function<bool(const TopicSurvey&)>& fits,
                 const char* what, std::vector<std::string>* warnings, Status* error) {
  if (!given.empty()) {
    const auto it = s.topics.find(given);
    if (it == s.topics.end())
      *error = NotFound(std::string("--") + what + "-topic " + given + " is not in the bag");
    else if (!fits(it->second)) {
      *error = InvalidArgument(std::string("--") + what + "-topic " + given + " has type " + it->second.info.type);
    }
    return given;
  }
  std::vector<std::string> candidates;
  for (const auto& name : s.order) {
    const TopicSurvey& t = s.topics.at(name);
    if (fits(t) && t.info.messages > 0) candidates.push_back(name);
  }
  if (candidates.empty()) return {};
  // The busiest topic of the type (a raw and a filtered cloud: the raw one has as many messages, take the first).
  std::string best = candidates.front();
  for (const auto& c : candidates) {
    if (s.topics.at(c).info.messages > s.topics.at(best).info.messages) best = c;
  }
  if (candidates.size() > 1) {
    warnings->push_back(std::string(what) + ": " + std::to_string(candidates.size()) + " topics fit, took " + best +
                        " (choose with --" + what + "-topic)");
  }
  return best;
}

std::optional<Eigen::Isometry3d> lookup_tf(const Survey& s, const std::string& base, const std::string& frame) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  std::string f = frame;
  for (int depth = 0; depth < 64; ++depth) {
    if (f == base) return T;
    const auto it = s.tf_parent.find(f);
    if (it == s.tf_parent.end()) return std::nullopt;
    T = it->second.second * T;
    f = it->second.first;
  }
  return std::nullopt;
}

dataset::Extrinsic to_extrinsic(const Eigen::Isometry3d& T) {
  dataset::Extrinsic e;
  e.translation_m = T.translation();
  e.rotation = Eigen::Quaterniond(T.linear()).normalized();
  return e;
}

double measured_rate(const TopicSurvey& t, double fallback) {
  if (t.info.messages < 2 || t.last_ns <= t.first_ns) return fallback;
  const double hz = static_cast<double>(t.info.messages - 1) / (static_cast<double>(t.last_ns - t.first_ns) / 1e9);
  return std::round(hz * 1e6) / 1e6;  // the last digits of a mean are noise
}

}  // namespace

Result<Plan> make_plan(const std::string& bag, const RosbagImportOptions& options) {
  Survey s;
  FLEETMAP_RETURN_IF_ERROR(run_survey(bag, options, &s));
  Plan plan;
  BagInspection& in = plan.inspection;
  in.bag = bag;
  Status error;
  using Fits = std::function<bool(const TopicSurvey&)>;
  // heading: 1 the topic's name must say "heading", 0 it must not, -1 either.
  auto of_type = [](std::vector<std::string> types, int heading) -> Fits {
    return [types = std::move(types), heading](const TopicSurvey& t) {
      if (heading >= 0 && (heading == 1) != names_heading(t.info.name)) return false;
      return std::find(types.begin(), types.end(), t.info.type) != types.end();
    };
  };
  auto any_of_type = [&](std::vector<std::string> types) { return of_type(std::move(types), -1); };
  in.lidar_topic = pick(s, options.lidar_topic, any_of_type({kPointCloud2}), "lidar", &in.warnings, &error);
  in.imu_topic = pick(s, options.imu_topic, options.imu_topic.empty() ? of_type({kImu}, false) : any_of_type({kImu}),
                      "imu", &in.warnings, &error);
  in.gnss_topic = pick(s, options.gnss_topic, any_of_type({kNavSatFix}), "gnss", &in.warnings, &error);
  in.heading_topic = pick(s, options.heading_topic,
                          options.heading_topic.empty() ? of_type({kImu, kQuaternionStamped}, true)
                                                        : any_of_type({kImu, kQuaternionStamped}),
                          "heading", &in.warnings, &error);
  in.wheel_topic = pick(s, options.wheel_topic, any_of_type({kOdometry, kTwistStamped}), "wheel", &in.warnings, &error);
  FLEETMAP_RETURN_IF_ERROR(error);
  for (const auto& name : s.order) {
    const TopicSurvey& t = s.topics.at(name);
    BagTopicInfo info = t.info;
    if (t.info.messages > 0 && t.first_ns != INT64_MAX) {
      info.first_s = static_cast<double>(t.first_ns) * 1e-9;
      info.last_s = static_cast<double>(t.last_ns) * 1e-9;
      info.rate_hz = measured_rate(t, 0.0);
    }
    if (name == in.lidar_topic)
      info.role = "lidar";
    else if (name == in.imu_topic)
      info.role = "imu";
    else if (name == in.gnss_topic)
      info.role = "gnss";
    else if (name == in.heading_topic)
      info.role = "heading";
    else if (name == in.wheel_topic)
      info.role = "wheel";
    else if (name == "/tf_static")
      info.role = "tf_static";
    in.topics.push_back(info);
  }
  for (const auto& [child, parent] : s.tf_parent) in.tf_static.push_back(parent.first + " -> " + child);
  if (in.lidar_topic.empty() && in.imu_topic.empty() && in.gnss_topic.empty() && in.wheel_topic.empty()) {
    std::string found;
    for (const auto& t : in.topics) found += (found.empty() ? "" : ", ") + t.name + " (" + t.type + ")";
    return InvalidArgument(bag + ": none of the topics is a PointCloud2, Imu, NavSatFix, Odometry or TwistStamped" +
                           (found.empty() ? std::string(" (the bag has no topics)") : "; found: " + found));
  }
  for (const auto& [what, topic] : std::vector<std::pair<const char*, std::string>>{
           {"lidar", in.lidar_topic}, {"imu", in.imu_topic}, {"gnss", in.gnss_topic}, {"wheel", in.wheel_topic}}) {
    if (topic.empty()) in.warnings.push_back(std::string("no ") + what + " topic: the dataset's " + what + " is empty");
  }

  dataset::DatasetMetadata& md = plan.metadata;
  md.description = "imported from " + bag;
  md.scenario.simulated = false;
  md.noise = options.noise;
  md.lidar = dataset::make_16_beam_ring_model();
  md.lidar.model = "from-bag";
  md.lidar.min_range_m = options.min_range_m;
  md.lidar.max_range_m = options.max_range_m;

  // Time zero: the whole second at or before the earliest stamp, so that the
  // dataset's stamps keep the bag's sub-second digits.
  std::int64_t earliest = INT64_MAX;
  for (const std::string& topic : {in.lidar_topic, in.imu_topic, in.gnss_topic, in.heading_topic, in.wheel_topic}) {
    if (topic.empty()) continue;
    std::int64_t first = s.topics.at(topic).first_ns;
    if (topic == in.lidar_topic && s.min_point_time_s.count(topic) != 0) {
      first += static_cast<std::int64_t>(std::floor(s.min_point_time_s.at(topic) * 1e9));
    }
    earliest = std::min(earliest, first);
  }
  if (earliest == INT64_MAX) earliest = 0;
  plan.zero_ns = (earliest >= 0 ? earliest / kNsPerS : (earliest - kNsPerS + 1) / kNsPerS) * kNsPerS;
  md.start_unix_s = static_cast<double>(plan.zero_ns / kNsPerS);

  if (!in.lidar_topic.empty()) {
    const TopicSurvey& t = s.topics.at(in.lidar_topic);
    md.rates.lidar_hz = measured_rate(t, md.rates.lidar_hz);
    md.lidar.sweep_period_s = std::max(0.001, std::round(1000.0 / md.rates.lidar_hz) / 1000.0);
    if (s.layouts.count(in.lidar_topic) == 0) {
      return InvalidArgument(bag + ": the lidar topic " + in.lidar_topic + " has no messages");
    }
    const CloudLayout& layout = s.layouts.at(in.lidar_topic);
    in.cloud_fields = s.cloud_fields.at(in.lidar_topic);
    plan.time_from_azimuth = !layout.time.present();
    in.point_time = plan.time_from_azimuth ? "from azimuth (no per-point time field)" : "field " + layout.time_field;
    if (plan.time_from_azimuth) {
      md.description += "; point times derived from the azimuth (the clouds have no per-point time)";
      in.warnings.push_back("lidar: the clouds carry no per-point time; times derived from the azimuth");
    }
    if (!layout.ring.present()) {
      if (options.ring_elevations_deg.empty()) {
        return InvalidArgument(bag + ": the clouds on " + in.lidar_topic +
                               " have no ring field; give the beams' elevations with --ring-elevations");
      }
      plan.ring_by_elevation = true;
      md.lidar.elevations_deg = options.ring_elevations_deg;
    } else {
      // Rings sorted by their mean elevation, rounded to 0.01 deg: ring 0 is
      // the lowest beam whatever the driver's numbering (Ouster counts from the top).
      std::vector<std::pair<double, int>> by_elevation;
      for (const auto& [ring, stats] : s.rings.at(in.lidar_topic)) {
        if (stats.count == 0) continue;
        by_elevation.emplace_back(std::round(stats.sum_deg / static_cast<double>(stats.count) * 100.0) / 100.0, ring);
      }
      std::sort(by_elevation.begin(), by_elevation.end());
      if (by_elevation.empty() || by_elevation.size() > 255) {
        return InvalidArgument(bag + ": " + in.lidar_topic + " has " + std::to_string(by_elevation.size()) +
                               " rings in its first clouds (1..255 supported)");
      }
      md.lidar.elevations_deg.clear();
      for (std::size_t i = 0; i < by_elevation.size(); ++i) {
        double e = by_elevation[i].first;
        if (!md.lidar.elevations_deg.empty() && e <= md.lidar.elevations_deg.back()) {
          e = md.lidar.elevations_deg.back() + 0.01;  // two beams within 0.01 deg: keep them apart
        }
        md.lidar.elevations_deg.push_back(e);
        plan.ring_index[by_elevation[i].second] = static_cast<int>(i);
      }
    }
    in.ring_elevations_deg = md.lidar.elevations_deg;
    const double clouds = std::max(1, s.clouds_surveyed.at(in.lidar_topic));
    const double per_ring = static_cast<double>(s.points_surveyed[in.lidar_topic]) / clouds /
                            static_cast<double>(md.lidar.elevations_deg.size());
    if (per_ring >= 1.0) md.lidar.azimuth_resolution_deg = std::round(360.0 / per_ring * 1000.0) / 1000.0;
    if (options.lidar_to_base) {
      md.lidar_to_base = *options.lidar_to_base;
    } else if (const auto T = lookup_tf(s, options.base_frame, t.frame_id)) {
      md.lidar_to_base = to_extrinsic(*T);
    } else {
      in.warnings.push_back("no /tf_static transform from " + options.base_frame + " to the lidar frame '" +
                            t.frame_id + "': lidar_to_base is the identity (override with --lidar-to-base)");
    }
  }
  if (!in.imu_topic.empty()) {
    const TopicSurvey& t = s.topics.at(in.imu_topic);
    md.rates.imu_hz = measured_rate(t, md.rates.imu_hz);
    if (options.imu_to_base) {
      md.imu_to_base = *options.imu_to_base;
    } else if (const auto T = lookup_tf(s, options.base_frame, t.frame_id)) {
      md.imu_to_base = to_extrinsic(*T);
    } else {
      in.warnings.push_back("no /tf_static transform from " + options.base_frame + " to the IMU frame '" + t.frame_id +
                            "': imu_to_base is the identity (override with --imu-to-base)");
    }
  }
  if (!in.wheel_topic.empty()) md.rates.wheel_hz = measured_rate(s.topics.at(in.wheel_topic), md.rates.wheel_hz);
  if (!in.gnss_topic.empty()) md.rates.gnss_hz = measured_rate(s.topics.at(in.gnss_topic), md.rates.gnss_hz);
  if (options.origin) {
    md.origin = *options.origin;
  } else if (!in.gnss_topic.empty() && s.first_fix.count(in.gnss_topic) != 0) {
    const NavSatFix& f = s.first_fix.at(in.gnss_topic);
    md.origin = {f.latitude_deg, f.longitude_deg, f.altitude_m};
  } else {
    in.warnings.push_back("no GNSS fix and no --origin: the map frame's origin is nominal (0, 0, 0)");
  }
  // The antenna is a point: only the origin of its frame in base matters.
  if (options.gnss_antenna_in_base_m) {
    md.gnss_antenna_in_base_m = *options.gnss_antenna_in_base_m;
  } else if (!in.gnss_topic.empty()) {
    const std::string& frame = s.topics.at(in.gnss_topic).frame_id;
    if (const auto T = lookup_tf(s, options.base_frame, frame)) {
      md.gnss_antenna_in_base_m = T->translation();
    } else {
      in.warnings.push_back("no /tf_static transform from " + options.base_frame + " to the GNSS frame '" + frame +
                            "': the antenna is taken at base (override with --gnss-antenna-in-base)");
    }
  }
  in.gnss_antenna_in_base_m = md.gnss_antenna_in_base_m;
  return plan;
}

}  // namespace fleetmap::rosbag::bag_import
