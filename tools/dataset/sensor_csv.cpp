#include "tools/dataset/sensor_csv.hpp"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

namespace fleetmap::dataset {

namespace {

constexpr const char* kStamp = "%.6f";  // microseconds
constexpr const char* kAngle = "%.10f";  // 1e-10 deg ~ 0.01 mm on the ground
constexpr const char* kValue = "%.9g";
constexpr const char* kMetre = "%.4f";  // 0.1 mm
constexpr const char* kQuat = "%.9f";

Status row_error(const std::string& path, std::size_t row, const std::string& what) {
  // Row r of the table is line r + 2 of the file (after the header), when
  // the file has no blank lines, which is how writers make them.
  return InvalidArgument(path + ":" + std::to_string(row + 2) + ": " + what);
}

PoseStamped pose_from(const double* v) {
  PoseStamped p;
  p.stamp_s = v[0];
  p.position_m = Eigen::Vector3d(v[1], v[2], v[3]);
  p.orientation = Eigen::Quaterniond(v[7], v[4], v[5], v[6]);
  return p;
}

Status check_quaternion(const PoseStamped& p, const std::string& path, std::size_t row) {
  const double n = p.orientation.norm();
  if (std::abs(n - 1.0) > 1e-4) return row_error(path, row, "quaternion norm " + std::to_string(n) + " is not 1");
  return Status::Ok();
}

}  // namespace

std::vector<CsvColumn> imu_columns() {
  return {{"stamp_s", kStamp},  {"gyro_x_radps", kValue}, {"gyro_y_radps", kValue}, {"gyro_z_radps", kValue},
          {"acc_x_mps2", kValue}, {"acc_y_mps2", kValue}, {"acc_z_mps2", kValue}};
}
std::vector<CsvColumn> gnss_columns() {
  return {{"stamp_s", kStamp},      {"lat_deg", kAngle},        {"lon_deg", kAngle},
          {"alt_m", kMetre},        {"heading_rad", kValue},    {"heading_valid", "%.0f"},
          {"position_std_m", kValue}, {"heading_std_rad", kValue}};
}
std::vector<CsvColumn> wheel_columns() { return {{"stamp_s", kStamp}, {"speed_mps", kValue}}; }
std::vector<CsvColumn> ground_truth_columns() {
  return {{"stamp_s", kStamp}, {"x_m", kMetre}, {"y_m", kMetre}, {"z_m", kMetre},
          {"qx", kQuat},       {"qy", kQuat},   {"qz", kQuat},   {"qw", kQuat}};
}
std::vector<CsvColumn> truth_imu_bias_columns() {
  return {{"stamp_s", kStamp},           {"gyro_bias_x_radps", kValue}, {"gyro_bias_y_radps", kValue},
          {"gyro_bias_z_radps", kValue}, {"acc_bias_x_mps2", kValue},   {"acc_bias_y_mps2", kValue},
          {"acc_bias_z_mps2", kValue}};
}
std::vector<CsvColumn> truth_gnss_error_columns() {
  return {{"stamp_s", kStamp},           {"error_east_m", kMetre},      {"error_north_m", kMetre},
          {"error_up_m", kMetre},        {"heading_error_rad", "%.6f"}, {"multipath", "%.0f"},
          {"near_tall_building", "%.0f"}};
}
std::vector<std::string> column_names(const std::vector<CsvColumn>& columns) {
  std::vector<std::string> names;
  for (const auto& c : columns) names.push_back(c.name);
  return names;
}

void to_row(const ImuSample& m, double* row) {
  row[0] = m.stamp_s;
  for (int i = 0; i < 3; ++i) row[1 + i] = m.angular_velocity_radps[i];
  for (int i = 0; i < 3; ++i) row[4 + i] = m.linear_acceleration_mps2[i];
}
void to_row(const GnssFix& m, double* row) {
  row[0] = m.stamp_s;
  row[1] = m.lat_deg;
  row[2] = m.lon_deg;
  row[3] = m.alt_m;
  row[4] = m.heading_rad;
  row[5] = m.heading_valid ? 1.0 : 0.0;
  row[6] = m.position_std_m;
  row[7] = m.heading_std_rad;
}
void to_row(const WheelSpeed& m, double* row) {
  row[0] = m.stamp_s;
  row[1] = m.speed_mps;
}
void to_row(const PoseStamped& m, double* row) {
  const Eigen::Quaterniond q = m.orientation.normalized();
  row[0] = m.stamp_s;
  row[1] = m.position_m.x();
  row[2] = m.position_m.y();
  row[3] = m.position_m.z();
  row[4] = q.x();
  row[5] = q.y();
  row[6] = q.z();
  row[7] = q.w();
}

Result<std::vector<ImuSample>> read_imu_csv(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const NumericTable t, read_numeric_csv(path, column_names(imu_columns())));
  std::vector<ImuSample> out(t.rows);
  for (std::size_t r = 0; r < t.rows; ++r) {
    out[r].stamp_s = t.at(r, 0);
    out[r].angular_velocity_radps = Eigen::Vector3d(t.at(r, 1), t.at(r, 2), t.at(r, 3));
    out[r].linear_acceleration_mps2 = Eigen::Vector3d(t.at(r, 4), t.at(r, 5), t.at(r, 6));
  }
  return out;
}

Result<std::vector<GnssFix>> read_gnss_csv(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const NumericTable t, read_numeric_csv(path, column_names(gnss_columns())));
  std::vector<GnssFix> out(t.rows);
  for (std::size_t r = 0; r < t.rows; ++r) {
    GnssFix& f = out[r];
    f.stamp_s = t.at(r, 0);
    f.lat_deg = t.at(r, 1);
    f.lon_deg = t.at(r, 2);
    f.alt_m = t.at(r, 3);
    f.heading_rad = t.at(r, 4);
    if (t.at(r, 5) != 0.0 && t.at(r, 5) != 1.0) return row_error(path, r, "heading_valid must be 0 or 1");
    f.heading_valid = t.at(r, 5) == 1.0;
    // Radians from east in (-2π, 2π] covers both usual wrappings; a larger
    // magnitude is a heading in degrees.
    if (f.heading_valid && std::abs(f.heading_rad) > 2.0 * M_PI + 1e-6) {
      return row_error(
          path, r, "heading_rad " + std::to_string(f.heading_rad) + " is beyond 2 pi: headings are radians (degrees?)");
    }
    f.position_std_m = t.at(r, 6);
    f.heading_std_rad = t.at(r, 7);
    if (std::abs(f.lat_deg) > 90.0 || std::abs(f.lon_deg) > 180.0) {
      return row_error(path, r, "latitude/longitude out of range");
    }
    if (!(f.position_std_m > 0.0) || !(f.heading_std_rad > 0.0)) {
      return row_error(path, r, "reported standard deviations must be > 0");
    }
  }
  return out;
}

Result<std::vector<WheelSpeed>> read_wheel_csv(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const NumericTable t, read_numeric_csv(path, column_names(wheel_columns())));
  std::vector<WheelSpeed> out(t.rows);
  for (std::size_t r = 0; r < t.rows; ++r) out[r] = WheelSpeed{t.at(r, 0), t.at(r, 1)};
  return out;
}

Result<std::vector<PoseStamped>> read_ground_truth_csv(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const NumericTable t, read_numeric_csv(path, column_names(ground_truth_columns())));
  std::vector<PoseStamped> out(t.rows);
  for (std::size_t r = 0; r < t.rows; ++r) {
    out[r] = pose_from(&t.values[r * t.columns.size()]);
    FLEETMAP_RETURN_IF_ERROR(check_quaternion(out[r], path, r));
  }
  return out;
}

Status validate_truth_imu_bias_csv(const std::string& path) {
  return read_numeric_csv(path, column_names(truth_imu_bias_columns())).status();
}

Status validate_truth_gnss_error_csv(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const NumericTable t, read_numeric_csv(path, column_names(truth_gnss_error_columns())));
  for (std::size_t r = 0; r < t.rows; ++r) {
    for (std::size_t c : {5, 6}) {
      if (t.at(r, c) != 0.0 && t.at(r, c) != 1.0) return row_error(path, r, t.columns[c] + " must be 0 or 1");
    }
  }
  return Status::Ok();
}

Status write_tum(const std::string& path, const std::vector<PoseStamped>& poses) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (f == nullptr) return Unavailable("cannot create " + path + ": " + std::strerror(errno));
  double row[8];
  bool ok = true;
  for (const PoseStamped& p : poses) {
    to_row(p, row);
    ok = ok && std::fprintf(f, "%.6f %.4f %.4f %.4f %.9f %.9f %.9f %.9f\n", row[0], row[1], row[2], row[3], row[4],
                            row[5], row[6], row[7]) > 0;
  }
  ok = (std::fclose(f) == 0) && ok;
  if (!ok) return Unavailable("cannot write " + path);
  return Status::Ok();
}

Result<std::vector<PoseStamped>> read_tum(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot open " + path);
  std::vector<PoseStamped> out;
  std::string line;
  std::size_t line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    double v[8];
    for (double& x : v) {
      if (!(fields >> x)) {
        return InvalidArgument(path + ":" + std::to_string(line_no) + ": expected 8 numbers 't x y z qx qy qz qw'");
      }
      if (!std::isfinite(x)) return InvalidArgument(path + ":" + std::to_string(line_no) + ": value is not finite");
    }
    PoseStamped p = pose_from(v);
    if (!out.empty() && !(p.stamp_s > out.back().stamp_s)) {
      return InvalidArgument(path + ":" + std::to_string(line_no) + ": stamp does not increase");
    }
    if (std::abs(p.orientation.norm() - 1.0) > 1e-4) {
      return InvalidArgument(path + ":" + std::to_string(line_no) + ": quaternion is not unit");
    }
    out.push_back(p);
  }
  return out;
}

}  // namespace fleetmap::dataset
