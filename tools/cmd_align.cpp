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
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "localizer/cloud_alignment.hpp"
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
  double coarse_resolution_m = 0.0;  // 0: the default multiple of resolution; negative: single level
  double leaf_m = 0.2;
  long long sparse_points = -1;  // negative: the default; 0: no sparse stage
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

  CloudAlignmentSettings settings;
  settings.resolution_m = o.resolution_m;
  if (o.coarse_resolution_m < 0.0) {
    settings.coarse_factors.clear();
  } else if (o.coarse_resolution_m > 0.0) {
    // Coarse levels are composed from the fine statistics, so they must be
    // whole multiples of the fine resolution (one target frame for both).
    const double ratio = o.coarse_resolution_m / o.resolution_m;
    const double rounded = std::round(ratio);
    if (!(rounded >= 2.0 && rounded <= 64.0) || std::abs(ratio - rounded) > 1e-9 * ratio) {
      return InvalidArgument("--coarse-resolution must be 2 to 64 times --resolution (or negative for none)");
    }
    settings.coarse_factors = {static_cast<int>(rounded)};
  }
  settings.leaf_m = o.leaf_m;
  if (o.sparse_points >= 0) settings.sparse_points = static_cast<std::size_t>(o.sparse_points);
  settings.matcher.neighbours = static_cast<NdtNeighbours>(o.neighbours);
  settings.matcher.max_iterations = o.max_iterations;
  settings.matcher.num_threads = o.threads;

  const auto t_load = std::chrono::steady_clock::now();
  FLEETMAP_ASSIGN_OR_RETURN(auto source_file, load_cloud(o.source_path));
  FLEETMAP_ASSIGN_OR_RETURN(auto target_file, load_cloud(o.target_path));
  const double load_s = seconds_since(t_load);

  FLEETMAP_ASSIGN_OR_RETURN(auto aligner, CloudAligner::create(target_file, settings));
  FLEETMAP_ASSIGN_OR_RETURN(CloudAlignment alignment, aligner->align(source_file, guess_file));
  const NdtResult& r = alignment.ndt;
  const Eigen::Isometry3d& T = alignment.T_target_source;
  std::vector<double> resolutions;
  for (const int f : settings.coarse_factors) resolutions.push_back(f * settings.resolution_m);
  resolutions.push_back(settings.resolution_m);

  const Eigen::Matrix3d R = T.linear();
  const double yaw = std::atan2(R(1, 0), R(0, 0));
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  const double roll = std::atan2(R(2, 1), R(2, 2));
  const Vector6d sigma = r.covariance.diagonal().cwiseSqrt();
  if (o.json) {
    nlohmann::json m = nlohmann::json::array();
    for (int i = 0; i < 4; ++i) m.push_back({T(i, 0), T(i, 1), T(i, 2), T(i, 3)});
    nlohmann::json j = {{"T_target_source", m},
                        {"translation_m", {T.translation().x(), T.translation().y(), T.translation().z()}},
                        {"yaw_rad", yaw},
                        {"pitch_rad", pitch},
                        {"roll_rad", roll},
                        {"score", r.score},
                        {"iterations", r.iterations},
                        {"converged", r.converged},
                        {"termination", ndt_termination_name(r.termination)},
                        {"reason", r.reason},
                        {"source_points", alignment.source_points},
                        {"source_points_downsampled", alignment.source_points_downsampled},
                        {"source_points_sparse", alignment.sparse_points},
                        {"iterations_sparse", alignment.sparse_iterations},
                        {"iterations_full", alignment.fine_iterations},
                        {"target_points", aligner->target_points()},
                        {"target_cells", aligner->target().size()},
                        {"inlier_fraction", r.inlier_fraction},
                        {"resolutions_m", resolutions},
                        {"sigma_translation_m", {sigma(0), sigma(1), sigma(2)}},
                        {"sigma_rotation_rad", {sigma(3), sigma(4), sigma(5)}},
                        {"time_s",
                         {{"load", load_s},
                          {"build_target", aligner->build_s()},
                          {"downsample", alignment.downsample_s},
                          {"align", alignment.match_s}}}};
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
    std::printf(
        "points: source %zu (downsampled %zu at %.2f m, %zu of them for the first %d iterations), target %zu "
        "-> %zu cells at %.2f m\n",
        alignment.source_points, alignment.source_points_downsampled, settings.leaf_m, alignment.sparse_points,
        alignment.sparse_iterations, aligner->target_points(), aligner->target().size(), settings.resolution_m);
    std::printf("sigma (Hessian) translation_m = %.4f %.4f %.4f  rotation_deg = %.4f %.4f %.4f\n", sigma(0), sigma(1),
                sigma(2), sigma(3) * 180.0 / M_PI, sigma(4) * 180.0 / M_PI, sigma(5) * 180.0 / M_PI);
    std::printf("time_ms: align %.2f   (load %.1f, build target %.1f, downsample %.1f)\n", 1e3 * alignment.match_s,
                1e3 * load_s, 1e3 * aligner->build_s(), 1e3 * alignment.downsample_s);
  }
  return r.converged
             ? Status::Ok()
             : Aborted(std::string("did not converge: ") + ndt_termination_name(r.termination) + ": " + r.reason);
}

}  // namespace

void add_align_command(CLI::App& app, CommandContext& ctx) {
  auto opts = std::make_shared<AlignOptions>();
  CLI::App* align =
      app.add_subcommand("align", "Align SOURCE onto TARGET (PCD or PLY) with NDT; print T_target_source");
  align->add_option("source", opts->source_path, "Cloud to move (PCD or PLY)")->required();
  align->add_option("target", opts->target_path, "Cloud to align onto (PCD or PLY)")->required();
  align->add_option("--guess", opts->guess, "Initial T_target_source as X,Y,Z,YAW (metres, radians)");
  align->add_option("--resolution", opts->resolution_m, "NDT voxel size in metres (finest level)")
      ->check(CLI::PositiveNumber);
  align->add_option("--coarse-resolution", opts->coarse_resolution_m,
                    "Coarse level first, a whole multiple of --resolution (0: 2 x resolution, negative: none)");
  align->add_option("--leaf", opts->leaf_m, "Source voxel-grid downsampling in metres")->check(CLI::PositiveNumber);
  align
      ->add_option("--sparse-points", opts->sparse_points,
                   "Source points the coarse and first fine iterations use (default 1500; 0: all)")
      ->check(CLI::Range(0LL, 1LL << 40));
  align->add_option("--neighbours", opts->neighbours, "Cells per point: 1, 7 or 27");
  align->add_option("--max-iterations", opts->max_iterations, "Newton iterations per level")
      ->check(CLI::PositiveNumber);
  align->add_option("--threads", opts->threads, "Worker threads (0: all cores)")->check(CLI::NonNegativeNumber);
  align->add_flag("--json", opts->json, "Print the result as JSON");
  align->callback([opts, &ctx] {
    const Status s = run_align(*opts);
    if (!s.ok()) ctx.exit_code = report_failure("align", s);
  });
}

}  // namespace fleetmap::tools
