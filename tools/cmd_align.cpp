// fleetmap align SOURCE TARGET: aligns one point cloud (PCD or PLY) onto
// another with fleetmap's NDT and prints T_target_source, score, iterations,
// convergence and time. How users try the matcher on their own data.
//
// Files may carry large (UTM-like) coordinates: both clouds are shifted by
// their centroids before anything becomes float, and the result is shifted
// back, so the printed transform is in the files' own coordinates.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "localizer/ndt_matcher.hpp"
#include "localizer/ndt_target.hpp"
#include "localizer/voxel_downsample.hpp"
#include "mapserver/pcd_stream_reader.hpp"
#include "mapserver/ply_reader.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"

namespace fleetmap::tools {
namespace {

struct AlignOptions {
  std::string source_path;
  std::string target_path;
  std::string guess;  // x,y,z,yaw_rad
  double resolution_m = 1.0;
  double coarse_resolution_m = 0.0;  // 0: 2.5 x resolution; negative: single level
  double leaf_m = 0.2;
  int neighbours = 7;
  int max_iterations = 50;
  int threads = 0;
  bool json = false;
};

bool ends_with(const std::string& s, const std::string& suffix) {
  if (s.size() < suffix.size()) return false;
  for (std::size_t i = 0; i < suffix.size(); ++i) {
    if (std::tolower(static_cast<unsigned char>(s[s.size() - suffix.size() + i])) != suffix[i]) return false;
  }
  return true;
}

// All finite points of a PCD or PLY file, in double.
Result<std::vector<Eigen::Vector3d>> load_cloud(const std::string& path) {
  std::unique_ptr<PointStream> stream;
  if (ends_with(path, ".pcd")) {
    FLEETMAP_ASSIGN_OR_RETURN(auto pcd, PcdStreamReader::open(path));
    stream = std::move(pcd);
  } else if (ends_with(path, ".ply")) {
    FLEETMAP_ASSIGN_OR_RETURN(stream, open_ply_point_stream(path));
  } else {
    return InvalidArgument("'" + path + "': expected a .pcd or .ply file");
  }
  std::vector<Eigen::Vector3d> points;
  points.reserve(stream->info().declared_points);
  std::vector<SourcePoint> chunk(1 << 16);
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(std::size_t n, stream->read(chunk.data(), chunk.size()));
    if (n == 0) break;
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d p(chunk[i].x, chunk[i].y, chunk[i].z);
      if (p.allFinite()) points.push_back(p);
    }
  }
  if (points.empty()) return InvalidArgument("'" + path + "' has no finite points");
  return points;
}

Eigen::Vector3d centroid(const std::vector<Eigen::Vector3d>& points) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto& p : points) sum += p - points.front();  // relative: no loss at large coordinates
  return points.front() + sum / static_cast<double>(points.size());
}

Eigen::Isometry3d translation(const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = t;
  return T;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

Status run_align(const AlignOptions& o) {
  Eigen::Isometry3d guess_file = Eigen::Isometry3d::Identity();
  if (!o.guess.empty()) {
    FLEETMAP_ASSIGN_OR_RETURN(auto g, parse_number_list(o.guess, 4, 4, "--guess x,y,z,yaw"));
    guess_file.linear() = Eigen::AngleAxisd(g[3], Eigen::Vector3d::UnitZ()).toRotationMatrix();
    guess_file.translation() = Eigen::Vector3d(g[0], g[1], g[2]);
  }
  if (o.neighbours != 1 && o.neighbours != 7 && o.neighbours != 27) {
    return InvalidArgument("--neighbours must be 1, 7 or 27");
  }

  const auto t_load = std::chrono::steady_clock::now();
  FLEETMAP_ASSIGN_OR_RETURN(auto source_file, load_cloud(o.source_path));
  FLEETMAP_ASSIGN_OR_RETURN(auto target_file, load_cloud(o.target_path));
  const double load_s = seconds_since(t_load);

  // Target levels, coarse to fine, in the target file's frame (the target
  // frame's origin is near the target's centroid; NdtTarget keeps it).
  const auto t_build = std::chrono::steady_clock::now();
  std::vector<double> resolutions;
  const double coarse = o.coarse_resolution_m == 0.0 ? 2.5 * o.resolution_m : o.coarse_resolution_m;
  if (coarse > o.resolution_m) resolutions.push_back(coarse);
  resolutions.push_back(o.resolution_m);
  std::vector<std::shared_ptr<const NdtTarget>> levels;
  for (double r : resolutions) {
    NdtVoxelSettings voxel_settings;
    voxel_settings.resolution_m = r;
    FLEETMAP_ASSIGN_OR_RETURN(auto level, NdtTarget::from_points(target_file, voxel_settings, centroid(target_file)));
    levels.push_back(std::move(level));
  }
  const double build_s = seconds_since(t_build);

  // Source relative to its centroid, downsampled.
  const Eigen::Vector3d source_center = centroid(source_file);
  std::vector<Eigen::Vector3f> source_local;
  source_local.reserve(source_file.size());
  for (const auto& p : source_file) source_local.push_back((p - source_center).cast<float>());
  const auto t_down = std::chrono::steady_clock::now();
  FLEETMAP_ASSIGN_OR_RETURN(auto source, voxel_downsample(source_local, o.leaf_m));
  const double downsample_s = seconds_since(t_down);

  NdtMatcherSettings settings;
  settings.neighbours = static_cast<NdtNeighbours>(o.neighbours);
  settings.max_iterations = o.max_iterations;
  settings.num_threads = o.threads;
  FLEETMAP_ASSIGN_OR_RETURN(auto matcher, NdtMatcher::create(settings));
  std::vector<const NdtTarget*> pyramid;
  for (const auto& level : levels) pyramid.push_back(level.get());

  // T_target_source(file) = origin * T_target_source(target frame) * shift(source centre).
  const Eigen::Isometry3d T_file_target = translation(levels.back()->origin_m());
  const Eigen::Isometry3d T_source_local = translation(source_center);
  const Eigen::Isometry3d guess = T_file_target.inverse() * guess_file * T_source_local;
  FLEETMAP_ASSIGN_OR_RETURN(NdtResult r, matcher->align(pyramid, source, guess));
  const Eigen::Isometry3d T = T_file_target * r.T_target_source * T_source_local.inverse();

  const Eigen::Matrix3d R = T.linear();
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  const double roll = std::atan2(R(2, 1), R(2, 2));
  const Vector6d sigma = r.covariance.diagonal().cwiseSqrt();
  if (o.json) {
    nlohmann::json m = nlohmann::json::array();
    for (int i = 0; i < 4; ++i) m.push_back({T(i, 0), T(i, 1), T(i, 2), T(i, 3)});
    nlohmann::json j = {
        {"T_target_source", m},
        {"translation_m", {T.translation().x(), T.translation().y(), T.translation().z()}},
        {"yaw_rad", yaw}, {"pitch_rad", pitch}, {"roll_rad", roll},
        {"score", r.score}, {"iterations", r.iterations}, {"converged", r.converged},
        {"termination", ndt_termination_name(r.termination)}, {"reason", r.reason},
        {"source_points", source_file.size()}, {"source_points_downsampled", source.size()},
        {"target_points", target_file.size()}, {"target_cells", levels.back()->size()},
        {"inlier_fraction", r.inlier_fraction}, {"resolutions_m", resolutions},
        {"sigma_translation_m", {sigma(0), sigma(1), sigma(2)}}, {"sigma_rotation_rad", {sigma(3), sigma(4), sigma(5)}},
        {"time_s", {{"load", load_s}, {"build_target", build_s}, {"downsample", downsample_s}, {"align", r.elapsed_s}}}};
    std::cout << j.dump(2) << "\n";
  } else {
    std::printf("T_target_source =\n");
    for (int i = 0; i < 4; ++i) std::printf("  %12.6f %12.6f %12.6f %12.6f\n", T(i, 0), T(i, 1), T(i, 2), T(i, 3));
    std::printf("translation_m = %.4f %.4f %.4f   yaw/pitch/roll_deg = %.3f %.3f %.3f\n", T.translation().x(),
                T.translation().y(), T.translation().z(), yaw * 180.0 / M_PI, pitch * 180.0 / M_PI,
                roll * 180.0 / M_PI);
    std::printf("converged = %s (%s: %s)   iterations = %d   score = %.2f   inliers = %.1f%%\n",
                r.converged ? "true" : "false", ndt_termination_name(r.termination), r.reason.c_str(), r.iterations,
                r.score, 100.0 * r.inlier_fraction);
    std::printf("points: source %zu (downsampled %zu at %.2f m), target %zu -> %zu cells at %.2f m\n",
                source_file.size(), source.size(), o.leaf_m, target_file.size(), levels.back()->size(),
                o.resolution_m);
    std::printf("sigma (Hessian) translation_m = %.4f %.4f %.4f  rotation_deg = %.4f %.4f %.4f\n", sigma(0), sigma(1),
                sigma(2), sigma(3) * 180.0 / M_PI, sigma(4) * 180.0 / M_PI, sigma(5) * 180.0 / M_PI);
    std::printf("time_ms: align %.2f   (load %.1f, build target %.1f, downsample %.1f)\n", 1e3 * r.elapsed_s,
                1e3 * load_s, 1e3 * build_s, 1e3 * downsample_s);
  }
  return r.converged ? Status::Ok()
                     : Aborted(std::string("did not converge: ") + ndt_termination_name(r.termination) + ": " + r.reason);
}

}  // namespace

void add_align_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<AlignOptions>();
  CLI::App* align = app.add_subcommand("align", "Align SOURCE onto TARGET (PCD or PLY) with NDT; print T_target_source");
  align->add_option("source", opts->source_path, "Cloud to move (PCD or PLY)")->required();
  align->add_option("target", opts->target_path, "Cloud to align onto (PCD or PLY)")->required();
  align->add_option("--guess", opts->guess, "Initial T_target_source as X,Y,Z,YAW (metres, radians)");
  align->add_option("--resolution", opts->resolution_m, "NDT voxel size in metres (finest level)")
      ->check(CLI::PositiveNumber);
  align->add_option("--coarse-resolution", opts->coarse_resolution_m,
                    "Coarse level first (0: 2.5 x resolution, negative: none)");
  align->add_option("--leaf", opts->leaf_m, "Source voxel-grid downsampling in metres")->check(CLI::PositiveNumber);
  align->add_option("--neighbours", opts->neighbours, "Cells per point: 1, 7 or 27");
  align->add_option("--max-iterations", opts->max_iterations, "Newton iterations per level")->check(CLI::PositiveNumber);
  align->add_option("--threads", opts->threads, "Worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  align->add_flag("--json", opts->json, "Print the result as JSON");
  align->callback([opts, &ctx] {
    const Status s = run_align(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("align", s);
  });
}

}  // namespace fleetmap::tools
