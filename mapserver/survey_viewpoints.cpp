#include "mapserver/survey_viewpoints.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "mapserver/survey_level_landing.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {

namespace {

constexpr std::size_t kMaxLineBytes = 256;
constexpr double kRadPerDeg = 3.14159265358979323846 / 180.0;

// Whether p lies inside the viewpoint's vertical field of view, widened by
// the survey vehicle's tilt.
bool in_view(const SurveyViewpoint& v, const Eigen::Vector3d& p_m) {
  if (v.min_elevation_deg <= -90.0 && v.max_elevation_deg >= 90.0) return true;
  const Eigen::Vector3d d = p_m - v.position_m;
  const double elevation_deg = std::atan2(d.z(), d.head<2>().norm()) / kRadPerDeg;
  return elevation_deg >= v.min_elevation_deg - kSurveyTiltMarginDeg &&
         elevation_deg <= v.max_elevation_deg + kSurveyTiltMarginDeg;
}

// Where the beam of v nearest to p passes p's distance, if within
// sample_reach_m of it vertically (a level sensor: beam k climbs at
// elevation min + k * spacing); a beam over p, within that reach of where
// it comes down to p's height (SurveyReach::tops_need_a_descending_beam).
bool beam_passes(const SurveyViewpoint& v, const Eigen::Vector3d& p_m, const SurveyReach& reach,
                 Eigen::Vector3d& at_m) {
  const double sample_reach_m = reach.sample_reach_m;
  const Eigen::Vector3d d = p_m - v.position_m;
  const double h = d.head<2>().norm();
  at_m = p_m;
  if (h < sample_reach_m) return true;  // under or over the sensor: as near as it gets
  const double spacing = (v.max_elevation_deg - v.min_elevation_deg) / (v.beams - 1);
  const double elevation_deg = std::atan2(d.z(), h) / kRadPerDeg;
  const auto nearest = static_cast<int>(std::lround((elevation_deg - v.min_elevation_deg) / spacing));
  double best = sample_reach_m;
  bool found = false;
  const bool level = reach.face_normal.z() > 0.5;
  for (int k = std::max(0, nearest - 1); k <= std::min(v.beams - 1, nearest + 1); ++k) {
    const double slope = std::tan((v.min_elevation_deg + k * spacing) * kRadPerDeg);
    const double z = v.position_m.z() + h * slope;
    if (level) {
      // Level ground: only a beam that lands on it, over or under alike.
      if (!(slope < 0.0) || !beam_lands_on_level_place(-std::atan(slope), v.position_m.z() - p_m.z(), h, sample_reach_m,
                                                       reach.attitude_deg * kRadPerDeg))
        continue;
      at_m.z() = z;
      return true;
    }
    // Over the place: where it comes down to the place's height must be within reach.
    if (reach.tops_need_a_descending_beam && z > p_m.z() && !(slope < 0.0 && z - p_m.z() <= -slope * sample_reach_m))
      continue;
    if (std::abs(z - p_m.z()) <= best) {
      best = std::abs(z - p_m.z());
      at_m.z() = z;
      found = true;
    }
  }
  return found;
}

}  // namespace

int evenly_spaced_beams(const std::vector<double>& elevations_deg) {
  const std::size_t n = elevations_deg.size();
  if (n < 2 || n > kMaxViewpointBeams) return 0;
  const double spacing = (elevations_deg.back() - elevations_deg.front()) / static_cast<double>(n - 1);
  if (!(spacing > 0.0)) return 0;
  for (std::size_t k = 0; k < n; ++k) {
    const double expected = elevations_deg.front() + spacing * static_cast<double>(k);
    if (!(std::abs(elevations_deg[k] - expected) <= 0.02)) return 0;
  }
  return static_cast<int>(n);
}

Result<SurveyViewpoints> SurveyViewpoints::create(std::vector<SurveyViewpoint> viewpoints) {
  if (viewpoints.size() > kMaxSurveyViewpoints)
    return InvalidArgument("survey viewpoints: more than " + std::to_string(kMaxSurveyViewpoints));
  SurveyViewpoints out;
  for (std::size_t i = 0; i < viewpoints.size(); ++i) {
    const SurveyViewpoint& v = viewpoints[i];
    if (!v.position_m.allFinite() || v.position_m.cwiseAbs().maxCoeff() > 1e7)
      return InvalidArgument("survey viewpoints: viewpoint " + std::to_string(i) + " has no finite position");
    if (!(v.max_range_m > 0.0 && v.max_range_m <= kMaxSurveyRangeM))
      return InvalidArgument("survey viewpoints: viewpoint " + std::to_string(i) + " range must be in (0, 1000] m");
    if (!(v.min_elevation_deg >= -90.0 && v.min_elevation_deg < v.max_elevation_deg && v.max_elevation_deg <= 90.0))
      return InvalidArgument("survey viewpoints: viewpoint " + std::to_string(i) +
                             " needs -90 <= min_elevation_deg < max_elevation_deg <= 90");
    if (v.beams == 1 || v.beams < 0 || v.beams > static_cast<int>(kMaxViewpointBeams))
      return InvalidArgument("survey viewpoints: viewpoint " + std::to_string(i) + " needs 0 (unknown) or 2.." +
                             std::to_string(kMaxViewpointBeams) + " beams");
    out.max_range_m_ = std::max(out.max_range_m_, v.max_range_m);
  }
  out.viewpoints_ = std::move(viewpoints);
  // Cells of a quarter of the longest range: a query visits at most 9x9 of them.
  out.cell_m_ = std::max(1.0, out.max_range_m_ / 4.0);
  for (std::size_t i = 0; i < out.viewpoints_.size(); ++i) {
    const Eigen::Vector3d& p = out.viewpoints_[i].position_m;
    out.cells_[out.cell_of(p.x(), p.y())].push_back(static_cast<std::uint32_t>(i));
  }
  return out;
}

std::int64_t SurveyViewpoints::cell_of(double x_m, double y_m) const {
  const auto ix = static_cast<std::int64_t>(std::floor(x_m / cell_m_));
  const auto iy = static_cast<std::int64_t>(std::floor(y_m / cell_m_));
  return (ix << 32) ^ (iy & 0xffffffffLL);
}

void SurveyViewpoints::reaching(const Eigen::Vector3d& p_m, std::size_t max_count, std::vector<SurveySight>& out,
                                const SurveyReach& reach) const {
  out.clear();
  if (viewpoints_.empty() || max_count == 0 || !p_m.allFinite()) return;
  thread_local std::vector<std::uint32_t> candidates;
  thread_local std::vector<SurveySight> aims;
  candidates.clear();
  aims.clear();
  const auto cells_reach = static_cast<std::int64_t>(std::ceil(max_range_m_ / cell_m_));
  const auto cx = static_cast<std::int64_t>(std::floor(p_m.x() / cell_m_));
  const auto cy = static_cast<std::int64_t>(std::floor(p_m.y() / cell_m_));
  for (std::int64_t dx = -cells_reach; dx <= cells_reach; ++dx) {
    for (std::int64_t dy = -cells_reach; dy <= cells_reach; ++dy) {
      const auto it = cells_.find(((cx + dx) << 32) ^ ((cy + dy) & 0xffffffffLL));
      if (it == cells_.end()) continue;
      for (const std::uint32_t i : it->second) {
        const SurveyViewpoint& v = viewpoints_[i];
        if ((v.position_m - p_m).squaredNorm() > v.max_range_m * v.max_range_m) continue;
        if (!reach.face_normal.isZero() && reach.face_normal.dot(v.position_m - p_m) <= 0.0) continue;
        Eigen::Vector3d aim = p_m;
        const bool along_beam = v.beams >= 2 && reach.beam_pattern;
        if (along_beam) {
          if (!beam_passes(v, p_m, reach, aim)) continue;
        } else if (reach.field_of_view && !in_view(v, p_m)) {
          continue;
        }
        candidates.push_back(i);
        aims.push_back({v.position_m, aim, along_beam});
      }
    }
  }
  if (candidates.empty()) return;
  thread_local std::vector<std::uint32_t> order;  // candidates by path order
  order.resize(candidates.size());
  for (std::uint32_t k = 0; k < order.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(),
            [&](std::uint32_t a, std::uint32_t b) { return candidates[a] < candidates[b]; });
  const std::size_t n = std::min(max_count, candidates.size());
  for (std::size_t k = 0; k < n; ++k) {
    // Evenly spread, centred in each of n equal runs of the candidates.
    const std::uint32_t c = order[(2 * k + 1) * candidates.size() / (2 * n)];
    out.push_back(aims[c]);
  }
}

void thin_viewpoints(std::vector<TileViewpoint>& viewpoints, std::size_t max_count) {
  const std::size_t n = viewpoints.size();
  if (n <= max_count) return;
  if (max_count == 0) {
    viewpoints.clear();
    return;
  }
  if (max_count == 1) {
    viewpoints.resize(1);
    return;
  }
  // k-th kept = round(k (n - 1) / (max_count - 1)): increasing, first and last kept.
  for (std::size_t k = 0; k < max_count; ++k) {
    viewpoints[k] = viewpoints[(k * (n - 1) + (max_count - 1) / 2) / (max_count - 1)];
  }
  viewpoints.resize(max_count);
}

std::vector<TileViewpoint> SurveyViewpoints::seeing_tile(const TileGrid& grid, TileKey key,
                                                         std::size_t max_count) const {
  std::vector<TileViewpoint> out;
  if (viewpoints_.empty()) return out;
  const Box2d b = grid.bounds(key);
  const Eigen::Vector3d origin = grid.origin(key);
  const auto cell = [&](double v) { return static_cast<std::int64_t>(std::floor(v / cell_m_)); };
  std::vector<std::uint32_t> found;
  for (std::int64_t cx = cell(b.min_x - max_range_m_); cx <= cell(b.max_x + max_range_m_); ++cx) {
    for (std::int64_t cy = cell(b.min_y - max_range_m_); cy <= cell(b.max_y + max_range_m_); ++cy) {
      const auto it = cells_.find((cx << 32) ^ (cy & 0xffffffffLL));
      if (it == cells_.end()) continue;
      for (const std::uint32_t i : it->second) {
        const SurveyViewpoint& v = viewpoints_[i];
        const double dx = std::max({b.min_x - v.position_m.x(), 0.0, v.position_m.x() - b.max_x});
        const double dy = std::max({b.min_y - v.position_m.y(), 0.0, v.position_m.y() - b.max_y});
        if (dx * dx + dy * dy <= v.max_range_m * v.max_range_m) found.push_back(i);
      }
    }
  }
  std::sort(found.begin(), found.end());
  out.reserve(found.size());
  for (const std::uint32_t i : found) {
    const SurveyViewpoint& v = viewpoints_[i];
    const Eigen::Vector3d rel = v.position_m - Eigen::Vector3d(origin.x(), origin.y(), 0.0);
    out.push_back({static_cast<float>(rel.x()), static_cast<float>(rel.y()), static_cast<float>(rel.z()),
                   static_cast<float>(v.max_range_m), static_cast<float>(v.min_elevation_deg),
                   static_cast<float>(v.max_elevation_deg), static_cast<std::uint16_t>(v.beams)});
  }
  thin_viewpoints(out, max_count);
  return out;
}

Result<SurveyViewpoints> SurveyViewpoints::load_csv(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("survey viewpoints: cannot open " + path);
  std::vector<SurveyViewpoint> viewpoints;
  std::string line;
  std::size_t number = 0;
  bool with_elevations = false;
  bool with_beams = false;
  while (std::getline(in, line)) {
    ++number;
    if (line.size() > kMaxLineBytes)
      return InvalidArgument(path + ":" + std::to_string(number) + ": line longer than 256 bytes");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (number == 1) {
      if (line == "x_m,y_m,z_m,max_range_m,min_elevation_deg,max_elevation_deg,beams") {
        with_elevations = with_beams = true;
      } else if (line == "x_m,y_m,z_m,max_range_m,min_elevation_deg,max_elevation_deg") {
        with_elevations = true;
      } else if (line != "x_m,y_m,z_m,max_range_m") {
        return InvalidArgument(path +
                               ":1: expected the header "
                               "x_m,y_m,z_m,max_range_m[,min_elevation_deg,max_elevation_deg[,beams]]");
      }
      continue;
    }
    if (line.empty()) continue;
    if (viewpoints.size() >= kMaxSurveyViewpoints)
      return InvalidArgument(path + ": more than " + std::to_string(kMaxSurveyViewpoints) + " viewpoints");
    SurveyViewpoint v;
    char tail = 0;
    const int fields = with_beams ? 7 : with_elevations ? 6 : 4;
    double beams = 0.0;
    const int got = with_beams        ? std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf,%lf%c", &v.position_m.x(),
                                                    &v.position_m.y(), &v.position_m.z(), &v.max_range_m, &v.min_elevation_deg,
                                                    &v.max_elevation_deg, &beams, &tail)
                    : with_elevations ? std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf,%lf,%lf%c", &v.position_m.x(),
                                                    &v.position_m.y(), &v.position_m.z(), &v.max_range_m,
                                                    &v.min_elevation_deg, &v.max_elevation_deg, &tail)
                                      : std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf%c", &v.position_m.x(),
                                                    &v.position_m.y(), &v.position_m.z(), &v.max_range_m, &tail);
    if (got != fields)
      return InvalidArgument(path + ":" + std::to_string(number) + ": expected " + std::to_string(fields) + " numbers");
    if (!(beams >= 0.0 && beams <= kMaxViewpointBeams && beams == std::floor(beams)))
      return InvalidArgument(path + ":" + std::to_string(number) + ": beams must be a whole number in [0, " +
                             std::to_string(kMaxViewpointBeams) + "]");
    v.beams = static_cast<int>(beams);
    viewpoints.push_back(v);
  }
  if (in.bad()) return Unavailable("survey viewpoints: read error in " + path);
  Result<SurveyViewpoints> out = create(std::move(viewpoints));
  if (!out.ok()) return InvalidArgument(path + ": " + out.status().message());
  return out;
}

Status SurveyViewpoints::write_csv(const std::string& path, const std::vector<SurveyViewpoint>& viewpoints) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return InvalidArgument("survey viewpoints: cannot write " + path);
  out << "x_m,y_m,z_m,max_range_m,min_elevation_deg,max_elevation_deg,beams\n";
  char buffer[160];
  for (const SurveyViewpoint& v : viewpoints) {
    std::snprintf(buffer, sizeof buffer, "%.4f,%.4f,%.4f,%.2f,%.2f,%.2f,%d\n", v.position_m.x(), v.position_m.y(),
                  v.position_m.z(), v.max_range_m, v.min_elevation_deg, v.max_elevation_deg, v.beams);
    out << buffer;
  }
  out.flush();
  if (!out) return Unavailable("survey viewpoints: write failed for " + path);
  return Status::Ok();
}

}  // namespace fleetmap
