#include "mapserver/map_importer.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <sstream>

#include "mapserver/map_frame.hpp"
#include "mapserver/survey_viewpoints.hpp"
#include "mapserver/tile_grid.hpp"
#include "mapserver/voxel_downsample.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string describe_origin(const GeoOrigin& o) {
  std::ostringstream s;
  s.precision(10);
  s << o.lat_deg << "," << o.lon_deg << "," << o.alt_m;
  return s.str();
}

// The stored map, or the one this import will create (id 0 until created).
Result<std::pair<MapInfo, bool>> resolve_map(TileStore& store, const ImportSettings& settings) {
  auto existing = store.map_info(settings.map_name);
  if (existing.ok()) {
    const MapInfo& m = existing.value();
    if (settings.origin) {
      const GeoOrigin& a = *settings.origin;
      // 1e-9 degrees is 0.1 mm: anything larger is a different frame.
      if (std::abs(a.lat_deg - m.origin.lat_deg) > 1e-9 || std::abs(a.lon_deg - m.origin.lon_deg) > 1e-9 ||
          std::abs(a.alt_m - m.origin.alt_m) > 1e-4) {
        return FailedPrecondition("map '" + m.name + "' has origin " + describe_origin(m.origin) +
                                  "; this import says " + describe_origin(a) +
                                  " (the first import fixes a map's origin)");
      }
    }
    if (settings.tile_size_m && std::abs(*settings.tile_size_m - m.tile_size_m) > 1e-9) {
      return FailedPrecondition("map '" + m.name + "' has " + std::to_string(m.tile_size_m) +
                                " m tiles; this import asks for " + std::to_string(*settings.tile_size_m));
    }
    return std::make_pair(m, false);
  }
  if (existing.status().code() != StatusCode::kNotFound) return existing.status();
  if (!settings.origin) {
    return InvalidArgument("map '" + settings.map_name + "' does not exist yet: its first import needs an origin");
  }
  MapInfo m;
  m.name = settings.map_name;
  m.frame = "enu";
  m.origin = *settings.origin;
  m.tile_size_m = settings.tile_size_m.value_or(20.0);
  return std::make_pair(m, true);
}

// Checks and converts one chunk in place; returns how many points remain.
Result<std::size_t> to_map_frame(std::vector<SourcePoint>& chunk, std::size_t n, std::uint64_t first_index,
                                 const ImportSettings& settings, const MapFrame& frame, std::uint64_t& skipped_nan) {
  std::size_t kept = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const SourcePoint& p = chunk[i];
    if (std::isnan(p.x) || std::isnan(p.y) || std::isnan(p.z)) {
      ++skipped_nan;
      continue;
    }
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) {
      return InvalidArgument("point " + std::to_string(first_index + i) + " has an infinite coordinate");
    }
    if (!std::isfinite(p.intensity)) {
      return InvalidArgument("point " + std::to_string(first_index + i) + " has a non-finite intensity");
    }
    SourcePoint& q = chunk[kept++];
    q = p;
    q.x += settings.offset_m.x();
    q.y += settings.offset_m.y();
    q.z += settings.offset_m.z();
  }
  if (settings.frame == InputFrame::kUtm) {
    // GeographicLib's UTM reverse + LocalCartesian forward are const and
    // thread-safe; ~1 us per point, so the chunk is split across cores.
    std::atomic<std::size_t> first_bad{kept};
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, kept, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        SourcePoint& p = chunk[i];
        auto m = frame.from_utm(UtmCoordinate{settings.utm_zone, settings.utm_northern, p.x, p.y, p.z});
        if (!m.ok()) {
          std::size_t cur = first_bad.load();
          while (i < cur && !first_bad.compare_exchange_weak(cur, i)) {
          }
          return;
        }
        p.x = m->x();
        p.y = m->y();
        p.z = m->z();
      }
    });
    if (first_bad.load() < kept) {
      const SourcePoint& p = chunk[first_bad.load()];
      return InvalidArgument("a point at UTM " + std::to_string(p.x) + ", " + std::to_string(p.y) +
                             " cannot be converted to the map frame");
    }
  }
  return kept;
}

struct PendingTile {
  TileKey key;
  std::vector<TilePoint> points;
  std::vector<TileViewpoint> viewpoints;  // of the stored head when merging
  std::optional<TileVersionInfo> head;
  Status status;
  std::string blob;
};

}  // namespace

Result<ImportReport> import_points(TileStore& store, PointStream& input, const ImportSettings& settings) {
  ImportReport report;
  report.input_format = input.info().format;
  if (settings.frame == InputFrame::kUtm && (settings.utm_zone < 1 || settings.utm_zone > 60)) {
    return InvalidArgument("UTM import needs a zone 1..60");
  }
  if (!settings.offset_m.allFinite()) return InvalidArgument("offset is not finite");
  if (settings.viewpoints_per_tile < 1 || settings.viewpoints_per_tile > kMaxTileViewpoints) {
    return InvalidArgument("viewpoints per tile must be within [1, " + std::to_string(kMaxTileViewpoints) + "]");
  }
  std::optional<VoxelDownsampler> voxel;
  if (settings.voxel_m) {
    FLEETMAP_ASSIGN_OR_RETURN(voxel, VoxelDownsampler::create(*settings.voxel_m));
  }

  FLEETMAP_ASSIGN_OR_RETURN(auto resolved, resolve_map(store, settings));
  MapInfo map = resolved.first;
  const bool create = resolved.second;
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(map.origin));
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(map.tile_size_m));
  FLEETMAP_ASSIGN_OR_RETURN(auto partitioner, TilePartitioner::create(grid, settings.partition));

  // 1. Read, check, convert, partition. Nothing is written to the store yet.
  const auto t_read = Clock::now();
  ImportProgress progress;
  progress.points_declared = input.info().declared_points;
  std::vector<SourcePoint> chunk(std::max<std::size_t>(settings.chunk_points, 1));
  for (;;) {
    auto got = input.read(chunk.data(), chunk.size());
    if (!got.ok()) return got.status();
    const std::size_t n = got.value();
    if (n == 0) break;
    FLEETMAP_ASSIGN_OR_RETURN(std::size_t kept,
                              to_map_frame(chunk, n, report.points_read, settings, frame, report.points_skipped_nan));
    report.points_read += n;
    FLEETMAP_RETURN_IF_ERROR(partitioner->add(chunk.data(), kept));
    if (settings.stop_requested && settings.stop_requested()) return Aborted("import stopped while reading");
    if (settings.progress) {
      progress.points_read = report.points_read;
      settings.progress(progress);
    }
  }
  std::vector<SourcePoint>().swap(chunk);
  report.read_seconds = seconds_since(t_read);

  // 2. Write every tile in one batch. A new map is created inside it, so a
  // failure from here on leaves no empty map behind.
  const auto t_write = Clock::now();
  std::map<TileKey, TileVersionInfo> heads;
  std::unique_ptr<TileWriteBatch> batch;
  if (create) {
    FLEETMAP_ASSIGN_OR_RETURN(NewMapBatch created, store.begin_batch_with_new_map(map));
    map = created.map;
    batch = std::move(created.batch);
    report.map_created = true;
    report.revision_before = 0;
  } else {
    FLEETMAP_ASSIGN_OR_RETURN(report.revision_before, store.current_revision(map.id));
    FLEETMAP_ASSIGN_OR_RETURN(auto listed, store.list_heads(map.id, std::nullopt));
    for (TileVersionInfo& h : listed) heads.emplace(h.key, std::move(h));
    FLEETMAP_ASSIGN_OR_RETURN(batch, store.begin_batch(map.id));
  }
  report.map = map;
  const std::string message = settings.message.empty() ? "import " + input.info().path : settings.message;
  TileCodecOptions codec;
  codec.quantization_m = map.quantization_m;
  progress.phase = ImportProgress::Phase::kWriting;

  std::vector<PendingTile> group;
  group.reserve(kEncodeGroupTiles);
  auto flush_group = [&]() -> Status {
    // Merge + downsample + encode in parallel (independent tiles), commit in
    // key order on this thread (the batch is one transaction).
    tbb::parallel_for(std::size_t{0}, group.size(), [&](std::size_t i) {
      PendingTile& t = group[i];
      if (settings.merge_existing && t.head) {
        auto stored = store.read_head(map.id, t.key);
        if (!stored.ok()) {
          t.status = stored.status();
          return;
        }
        auto cloud = decode_tile(stored->bytes);
        if (!cloud.ok()) {
          t.status =
              cloud.status().with_context("stored tile " + std::to_string(t.key.ix) + "," + std::to_string(t.key.iy));
          return;
        }
        t.points.insert(t.points.end(), cloud->points.begin(), cloud->points.end());
        t.viewpoints = std::move(cloud->viewpoints);
      }
      // No sort needed for reproducible blobs: the codec stores points in
      // its own total (Morton, coordinates, intensity) order, so the same
      // points give the same bytes whatever order the external sort left.
      if (voxel) {
        VoxelDownsampler local = *voxel;  // scratch per task
        t.status = local.apply(t.points);
        if (!t.status.ok()) return;
      }
      TileCloud cloud;
      cloud.key = t.key;
      cloud.has_intensity = input.info().has_intensity;
      cloud.points = std::move(t.points);
      if (settings.viewpoints) {
        // Merged tiles were seen from both surveys.
        std::vector<TileViewpoint> seen_from = settings.viewpoints->seeing_tile(grid, t.key, kMaxTileViewpoints);
        t.viewpoints.insert(t.viewpoints.end(), seen_from.begin(), seen_from.end());
        thin_viewpoints(t.viewpoints, settings.viewpoints_per_tile);
      }
      cloud.viewpoints = std::move(t.viewpoints);
      auto blob = encode_tile(cloud, codec);
      t.points = std::move(cloud.points);
      if (!blob.ok()) {
        t.status = blob.status().with_context("tile " + std::to_string(t.key.ix) + "," + std::to_string(t.key.iy));
        return;
      }
      t.blob = std::move(blob).value();
    });
    for (PendingTile& t : group) {
      FLEETMAP_RETURN_IF_ERROR(t.status);
      report.points_stored += t.points.size();
      if (t.head && sha256_hex(t.blob) == t.head->content_hash) {
        ++report.tiles_unchanged;
        continue;
      }
      CommitRequest req;
      req.key = t.key;
      req.based_on_version = t.head ? std::optional<std::int64_t>(t.head->version) : std::nullopt;
      req.point_count = t.points.size();
      req.author = settings.author;
      req.source = VersionSource::kSurvey;
      req.state = VersionState::kPublished;
      req.message = message;
      req.blob = std::move(t.blob);
      report.blob_bytes += req.blob.size();
      auto committed = batch->commit(req);
      if (!committed.ok()) return committed.status();
      ++(t.head ? report.tiles_updated : report.tiles_created);
    }
    progress.tiles_written += group.size();
    if (settings.progress) settings.progress(progress);
    group.clear();
    return Status::Ok();
  };

  FLEETMAP_RETURN_IF_ERROR(partitioner->for_each_tile([&](TileKey key, std::vector<TilePoint>& points) -> Status {
    if (settings.stop_requested && settings.stop_requested()) return Aborted("import stopped while writing tiles");
    PendingTile t;
    t.key = key;
    t.points.swap(points);
    const auto it = heads.find(key);
    if (it != heads.end()) t.head = it->second;
    group.push_back(std::move(t));
    return group.size() == kEncodeGroupTiles ? flush_group() : Status::Ok();
  }));
  FLEETMAP_RETURN_IF_ERROR(flush_group());
  FLEETMAP_RETURN_IF_ERROR(batch->finish());
  FLEETMAP_ASSIGN_OR_RETURN(report.revision_after, store.current_revision(map.id));
  report.partition = partitioner->stats();
  report.write_seconds = seconds_since(t_write);
  return report;
}

}  // namespace fleetmap
