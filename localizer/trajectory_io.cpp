#include "localizer/trajectory_io.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace fleetmap {
namespace {

constexpr const char* kCsvColumns =
    "t,x,y,z,qx,qy,qz,qw,std_x,std_y,std_yaw,status,flags,alarm,ndt_score,ndt_iterations,ndt_inliers,processing_ms";
constexpr int kCsvColumnCount = 18;

std::vector<std::string> split(const std::string& line, char sep) {
  std::vector<std::string> fields;
  if (sep == ' ') {
    std::istringstream in(line);
    std::string f;
    while (in >> f) fields.push_back(f);
    return fields;
  }
  std::string current;
  for (char c : line) {
    if (c == sep) {
      fields.push_back(current);
      current.clear();
    } else if (c != '\r') {
      current.push_back(c);
    }
  }
  fields.push_back(current);
  return fields;
}

bool parse_double(const std::string& s, double& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

}  // namespace

void write_trajectory_header(std::ostream& os, TrajectoryFormat format, const std::string& method) {
  if (format == TrajectoryFormat::kTum) {
    os << "# timestamp tx ty tz qx qy qz qw (fleetmap " << method << ", map frame)\n";
    return;
  }
  os << "# fleetmap trajectory v1 method=" << method << "\n" << kCsvColumns << "\n";
}

void write_trajectory_row(std::ostream& os, TrajectoryFormat format, const PoseEstimate& e) {
  char buf[512];
  const Eigen::Quaterniond q = e.orientation.normalized();
  if (format == TrajectoryFormat::kTum) {
    std::snprintf(buf, sizeof(buf), "%.6f %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n", e.stamp_s, e.position_m.x(),
                  e.position_m.y(), e.position_m.z(), q.x(), q.y(), q.z(), q.w());
    os << buf;
    return;
  }
  std::snprintf(buf, sizeof(buf),
                "%.6f,%.6f,%.6f,%.6f,%.9f,%.9f,%.9f,%.9f,%.5f,%.5f,%.6f,%s,%u,%d,%.5f,%d,%.4f,%.3f\n", e.stamp_s,
                e.position_m.x(), e.position_m.y(), e.position_m.z(), q.x(), q.y(), q.z(), q.w(), e.std_x_m, e.std_y_m,
                e.std_yaw_rad, status_name(e.status), e.flags, e.divergence_alarm ? 1 : 0, e.ndt_score,
                e.ndt_iterations, e.ndt_inlier_fraction, e.processing_s * 1e3);
  os << buf;
}

Result<Trajectory> parse_trajectory(const std::string& text, const std::string& source) {
  Trajectory traj;
  std::istringstream in(text);
  std::string line;
  int line_no = 0;
  int format = -1;  // 0 csv, 1 tum
  auto fail = [&](const std::string& what) {
    return InvalidArgument(source + ":" + std::to_string(line_no) + ": " + what);
  };
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) continue;
    if (line[0] == '#') {
      const auto pos = line.find("method=");
      if (pos != std::string::npos) traj.method = line.substr(pos + 7);
      continue;
    }
    if (line.rfind("t,", 0) == 0) {
      if (line != kCsvColumns) return fail("unknown CSV columns (expected " + std::string(kCsvColumns) + ")");
      format = 0;
      continue;
    }
    if (format < 0) format = line.find(',') == std::string::npos ? 1 : 0;
    const auto fields = split(line, format == 0 ? ',' : ' ');
    const std::size_t expected = format == 0 ? kCsvColumnCount : 8;
    if (fields.size() != expected) {
      return fail("expected " + std::to_string(expected) + " columns, found " + std::to_string(fields.size()));
    }
    double v[8];
    for (int i = 0; i < 8; ++i) {
      if (!parse_double(fields[static_cast<std::size_t>(i)], v[i]) || !std::isfinite(v[i])) {
        return fail("column " + std::to_string(i + 1) + " is not a finite number: '" +
                    fields[static_cast<std::size_t>(i)] + "'");
      }
    }
    PoseEstimate e;
    e.stamp_s = v[0];
    e.position_m = {v[1], v[2], v[3]};
    e.orientation = Eigen::Quaterniond(v[7], v[4], v[5], v[6]);
    if (std::abs(e.orientation.norm() - 1.0) > 1e-3) return fail("quaternion is not unit length");
    e.orientation.normalize();
    e.status = LocalizerStatus::kTracking;
    if (format == 0) {
      double extra[10];
      const int numeric[] = {8, 9, 10, 12, 13, 14, 15, 16, 17};
      for (int i : numeric) {
        if (!parse_double(fields[static_cast<std::size_t>(i)], extra[i - 8])) {
          return fail("column " + std::to_string(i + 1) + " is not a number");
        }
      }
      e.std_x_m = extra[0];
      e.std_y_m = extra[1];
      e.std_yaw_rad = extra[2];
      const auto status = parse_status(fields[11]);
      if (!status) return fail("unknown status '" + fields[11] + "'");
      e.status = *status;
      e.flags = static_cast<std::uint32_t>(extra[4]);
      e.divergence_alarm = extra[5] != 0.0;
      e.ndt_score = extra[6];
      e.ndt_iterations = static_cast<int>(extra[7]);
      e.ndt_inlier_fraction = extra[8];
      e.processing_s = extra[9] * 1e-3;
    }
    if (!traj.poses.empty() && e.stamp_s < traj.poses.back().stamp_s) return fail("time goes backwards");
    traj.poses.push_back(e);
  }
  return traj;
}

Result<Trajectory> read_trajectory(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("cannot open trajectory " + path);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return parse_trajectory(buffer.str(), path);
}

std::vector<PoseStamped> to_pose_stamped(const std::vector<PoseEstimate>& poses) {
  std::vector<PoseStamped> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back({p.stamp_s, p.position_m, p.orientation});
  return out;
}

}  // namespace fleetmap
