#include "mapserver/survey_viewpoints.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace fleetmap {

namespace {

constexpr std::size_t kMaxLineBytes = 256;

}  // namespace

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

void SurveyViewpoints::reaching(const Eigen::Vector3d& p_m, std::size_t max_count,
                                std::vector<Eigen::Vector3d>& out) const {
  out.clear();
  if (viewpoints_.empty() || max_count == 0 || !p_m.allFinite()) return;
  thread_local std::vector<std::uint32_t> candidates;
  candidates.clear();
  const auto reach = static_cast<std::int64_t>(std::ceil(max_range_m_ / cell_m_));
  const auto cx = static_cast<std::int64_t>(std::floor(p_m.x() / cell_m_));
  const auto cy = static_cast<std::int64_t>(std::floor(p_m.y() / cell_m_));
  for (std::int64_t dx = -reach; dx <= reach; ++dx) {
    for (std::int64_t dy = -reach; dy <= reach; ++dy) {
      const auto it = cells_.find(((cx + dx) << 32) ^ ((cy + dy) & 0xffffffffLL));
      if (it == cells_.end()) continue;
      for (const std::uint32_t i : it->second) {
        const SurveyViewpoint& v = viewpoints_[i];
        if ((v.position_m - p_m).squaredNorm() <= v.max_range_m * v.max_range_m) candidates.push_back(i);
      }
    }
  }
  if (candidates.empty()) return;
  std::sort(candidates.begin(), candidates.end());
  const std::size_t n = std::min(max_count, candidates.size());
  for (std::size_t k = 0; k < n; ++k) {
    // Evenly spread, centred in each of n equal runs of the candidates.
    const std::size_t index = (2 * k + 1) * candidates.size() / (2 * n);
    out.push_back(viewpoints_[candidates[index]].position_m);
  }
}

Result<SurveyViewpoints> SurveyViewpoints::load_csv(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("survey viewpoints: cannot open " + path);
  std::vector<SurveyViewpoint> viewpoints;
  std::string line;
  std::size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.size() > kMaxLineBytes)
      return InvalidArgument(path + ":" + std::to_string(number) + ": line longer than 256 bytes");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (number == 1) {
      if (line != "x_m,y_m,z_m,max_range_m")
        return InvalidArgument(path + ":1: expected the header x_m,y_m,z_m,max_range_m");
      continue;
    }
    if (line.empty()) continue;
    if (viewpoints.size() >= kMaxSurveyViewpoints)
      return InvalidArgument(path + ": more than " + std::to_string(kMaxSurveyViewpoints) + " viewpoints");
    SurveyViewpoint v;
    char tail = 0;
    if (std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf%c", &v.position_m.x(), &v.position_m.y(), &v.position_m.z(),
                    &v.max_range_m, &tail) != 4)
      return InvalidArgument(path + ":" + std::to_string(number) + ": expected four numbers");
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
  out << "x_m,y_m,z_m,max_range_m\n";
  char buffer[128];
  for (const SurveyViewpoint& v : viewpoints) {
    std::snprintf(buffer, sizeof buffer, "%.4f,%.4f,%.4f,%.2f\n", v.position_m.x(), v.position_m.y(), v.position_m.z(),
                  v.max_range_m);
    out << buffer;
  }
  out.flush();
  if (!out) return Unavailable("survey viewpoints: write failed for " + path);
  return Status::Ok();
}

}  // namespace fleetmap
