#include "tools/dataset/kitti_text.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include <Eigen/SVD>

#include "tools/dataset/internal/read_file.hpp"

namespace fleetmap::dataset::kitti {

namespace {

// Lines without their terminators; trailing blank lines dropped.
std::vector<std::string> split_lines(const std::string& text) {
  std::vector<std::string> lines;
  std::size_t begin = 0;
  while (begin <= text.size()) {
    std::size_t end = text.find('\n', begin);
    if (end == std::string::npos) end = text.size();
    std::string line = text.substr(begin, end - begin);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(std::move(line));
    begin = end + 1;
  }
  while (!lines.empty() && lines.back().find_first_not_of(" \t") == std::string::npos) lines.pop_back();
  return lines;
}

std::string where(const std::string& path, std::size_t line_index) {
  return path + ":" + std::to_string(line_index + 1);
}

// Parses all whitespace-separated numbers of `s` into `out`. Returns false at
// the first token that is not entirely a number (NaN/inf parse; the caller
// checks finiteness so that the error can say which).
bool parse_numbers(const std::string& s, std::vector<double>* out) {
  out->clear();
  const char* p = s.c_str();
  while (true) {
    while (*p == ' ' || *p == '\t') ++p;
    if (*p == '\0') return true;
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(p, &end);
    if (end == p || (*end != '\0' && *end != ' ' && *end != '\t')) return false;
    out->push_back(v);
    p = end;
  }
}

std::int64_t days_from_civil(std::int64_t y, unsigned m, unsigned d) {
  // Howard Hinnant's proleptic Gregorian day count (days since 1970-01-01).
  y -= m <= 2 ? 1 : 0;
  const std::int64_t era = (y >= 0 ? y : y - 399) / 400;
  const auto yoe = static_cast<unsigned>(y - era * 400);
  const unsigned doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
  const unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
  return era * 146097 + static_cast<std::int64_t>(doe) - 719468;
}

bool all_digits(const std::string& s, std::size_t pos, std::size_t n) {
  if (pos + n > s.size()) return false;
  return std::all_of(s.begin() + static_cast<std::ptrdiff_t>(pos), s.begin() + static_cast<std::ptrdiff_t>(pos + n),
                     [](char c) { return c >= '0' && c <= '9'; });
}

int digits(const std::string& s, std::size_t pos, std::size_t n) { return std::atoi(s.substr(pos, n).c_str()); }

}  // namespace

Result<WallTime> parse_wall_time(const std::string& raw, const std::string& at) {
  std::string s = raw;
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.pop_back();
  const auto bad = [&](const char* why) {
    return InvalidArgument(at + ": bad timestamp \"" + raw + "\" (" + why +
                           "; expected YYYY-MM-DD HH:MM:SS.fffffffff)");
  };
  if (s.size() < 19 || !all_digits(s, 0, 4) || s[4] != '-' || !all_digits(s, 5, 2) || s[7] != '-' ||
      !all_digits(s, 8, 2) || s[10] != ' ' || !all_digits(s, 11, 2) || s[13] != ':' || !all_digits(s, 14, 2) ||
      s[16] != ':' || !all_digits(s, 17, 2)) {
    return bad("malformed");
  }
  const int year = digits(s, 0, 4), month = digits(s, 5, 2), day = digits(s, 8, 2);
  const int hour = digits(s, 11, 2), minute = digits(s, 14, 2), second = digits(s, 17, 2);
  if (month < 1 || month > 12 || day < 1 || day > 31 || hour > 23 || minute > 59 || second > 60) {
    return bad("field out of range");
  }
  std::int64_t nanos = 0;
  if (s.size() > 19) {
    const std::size_t n = s.size() - 20;
    if (s[19] != '.' || n == 0 || n > 9 || !all_digits(s, 20, n)) return bad("bad fraction");
    nanos = std::atoll(s.substr(20).c_str());
    for (std::size_t k = n; k < 9; ++k) nanos *= 10;
  }
  WallTime t;
  t.unix_s = days_from_civil(year, static_cast<unsigned>(month), static_cast<unsigned>(day)) * 86400 + hour * 3600 +
             minute * 60 + second;
  t.nanos = nanos;
  return t;
}

Result<std::vector<WallTime>> read_wall_times(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::string text, internal::read_whole_file(path));
  const std::vector<std::string> lines = split_lines(text);
  std::vector<WallTime> out;
  out.reserve(lines.size());
  for (std::size_t i = 0; i < lines.size(); ++i) {
    FLEETMAP_ASSIGN_OR_RETURN(const WallTime t, parse_wall_time(lines[i], where(path, i)));
    if (!out.empty() && !(out.back() < t)) {
      return InvalidArgument(where(path, i) + ": timestamp " + lines[i] + " is not after the previous line's");
    }
    out.push_back(t);
  }
  return out;
}

Result<std::vector<double>> read_seconds(const std::string& path) {
  FLEETMAP_ASSIGN_OR_RETURN(const auto rows, read_number_rows(path, 1));
  std::vector<double> out;
  out.reserve(rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (!out.empty() && !(rows[i][0] > out.back())) {
      return InvalidArgument(where(path, i) + ": time " + std::to_string(rows[i][0]) +
                             " s is not after the previous line's " + std::to_string(out.back()) + " s");
    }
    out.push_back(rows[i][0]);
  }
  return out;
}

Result<std::vector<std::vector<double>>> read_number_rows(const std::string& path, int fields) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::string text, internal::read_whole_file(path));
  const std::vector<std::string> lines = split_lines(text);
  std::vector<std::vector<double>> rows(lines.size());
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (!parse_numbers(lines[i], &rows[i])) return InvalidArgument(where(path, i) + ": not a row of numbers");
    if (rows[i].size() != static_cast<std::size_t>(fields)) {
      return InvalidArgument(where(path, i) + ": expected " + std::to_string(fields) + " values, found " +
                             std::to_string(rows[i].size()));
    }
    for (std::size_t k = 0; k < rows[i].size(); ++k) {
      if (!std::isfinite(rows[i][k])) {
        return InvalidArgument(where(path, i) + ": value " + std::to_string(k + 1) + " is not finite");
      }
    }
  }
  return rows;
}

Result<std::map<std::string, std::vector<double>>> read_calibration(const std::string& path,
                                                                     const std::map<std::string, int>& required) {
  FLEETMAP_ASSIGN_OR_RETURN(const std::string text, internal::read_whole_file(path));
  const std::vector<std::string> lines = split_lines(text);
  std::map<std::string, std::vector<double>> out;
  std::map<std::string, std::size_t> line_of;
  std::vector<double> values;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const std::size_t colon = lines[i].find(':');
    if (colon == std::string::npos) continue;
    std::string key = lines[i].substr(0, colon);
    key.erase(0, key.find_first_not_of(" \t"));
    if (!parse_numbers(lines[i].substr(colon + 1), &values)) {
      if (required.count(key) != 0) return InvalidArgument(where(path, i) + ": " + key + " is not a row of numbers");
      continue;
    }
    for (const double v : values) {
      if (!std::isfinite(v)) return InvalidArgument(where(path, i) + ": " + key + " has a non-finite value");
    }
    out[key] = values;
    line_of[key] = i;
  }
  for (const auto& [key, count] : required) {
    const auto it = out.find(key);
    if (it == out.end()) return InvalidArgument(path + ": no \"" + key + ":\" line");
    if (it->second.size() != static_cast<std::size_t>(count)) {
      return InvalidArgument(where(path, line_of[key]) + ": " + key + " has " + std::to_string(it->second.size()) +
                             " values, expected " + std::to_string(count));
    }
  }
  return out;
}

Eigen::Isometry3d isometry_from_r_t(const std::vector<double>& r9, const std::vector<double>& t3) {
  Eigen::Matrix3d r;
  r << r9[0], r9[1], r9[2], r9[3], r9[4], r9[5], r9[6], r9[7], r9[8];
  // Nearest rotation (polar decomposition) so that quaternions built from it are exact.
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d rot = svd.matrixU() * svd.matrixV().transpose();
  if (rot.determinant() < 0.0) {
    Eigen::Matrix3d flip = Eigen::Matrix3d::Identity();
    flip(2, 2) = -1.0;
    rot = svd.matrixU() * flip * svd.matrixV().transpose();
  }
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = rot;
  t.translation() = Eigen::Vector3d(t3[0], t3[1], t3[2]);
  return t;
}

Eigen::Isometry3d isometry_from_3x4(const std::vector<double>& v, std::size_t f) {
  return isometry_from_r_t({v[f + 0], v[f + 1], v[f + 2], v[f + 4], v[f + 5], v[f + 6], v[f + 8], v[f + 9], v[f + 10]},
                           {v[f + 3], v[f + 7], v[f + 11]});
}

bool is_regular_file(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode);
}

Result<std::vector<std::string>> list_files(const std::string& dir, const std::string& extension) {
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) return NotFound("directory " + dir + " not found");
  std::vector<std::string> out;
  for (std::filesystem::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.size() > extension.size() && name.compare(name.size() - extension.size(), extension.size(), extension) == 0 &&
        it->is_regular_file(ec)) {
      out.push_back(it->path().string());
    }
  }
  if (ec) return Unavailable("cannot list " + dir + ": " + ec.message());
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace fleetmap::dataset::kitti
