#include "storage/store_migration.hpp"

#include <charconv>
#include <cstring>
#include <optional>
#include <string_view>
#include <utility>

#include "storage/sha256.hpp"
#include "storage/store_validation.hpp"

namespace fleetmap {
namespace {

constexpr std::size_t kScanPage = 1000;

// Feeds typed fields into a SHA-256 so that no two row sequences serialize
// alike: strings carry their length, optionals a presence byte, doubles their
// exact bits.
class RowHasher {
 public:
  RowHasher& add(std::int64_t v) {
    char bytes[8];
    for (int i = 0; i < 8; ++i) bytes[i] = static_cast<char>((static_cast<std::uint64_t>(v) >> (8 * i)) & 0xFF);
    sha_.update(std::string_view(bytes, 8));
    return *this;
  }
  RowHasher& add(std::uint64_t v) { return add(static_cast<std::int64_t>(v)); }
  RowHasher& add(std::int32_t v) { return add(std::int64_t{v}); }
  RowHasher& add(bool v) { return add(std::int64_t{v ? 1 : 0}); }
  RowHasher& add(double v) {
    std::int64_t bits = 0;
    static_assert(sizeof bits == sizeof v, "IEEE double");
    std::memcpy(&bits, &v, sizeof bits);
    return add(bits);
  }
  RowHasher& add(std::string_view s) {
    add(static_cast<std::int64_t>(s.size()));
    sha_.update(s);
    return *this;
  }
  RowHasher& add(const std::string& s) { return add(std::string_view(s)); }
  RowHasher& add(const char* s) { return add(std::string_view(s)); }
  template <typename T>
  RowHasher& add(const std::optional<T>& v) {
    add(v.has_value());
    if (v) add(*v);
    return *this;
  }
  std::string finish() { return sha_.finish_hex(); }

 private:
  Sha256Stream sha_;
};

void hash_version(RowHasher& h, const VersionRecord& r) {
  const TileVersionInfo& v = r.info;
  h.add(v.key.ix).add(v.key.iy).add(v.version).add(v.parent_version).add(v.author).add(to_string(v.source));
  h.add(to_string(v.state)).add(v.created_unix_ms).add(v.message).add(v.point_count).add(v.content_hash);
  h.add(v.blob_bytes).add(v.revision).add(v.rollback_of).add(v.evidence_json);
  h.add(r.reviewed_by).add(r.review_note).add(r.reviewed_unix_ms);
}

void hash_report(RowHasher& h, const MismatchReport& r) {
  h.add(r.id).add(r.report_uid).add(r.key.ix).add(r.key.iy).add(r.robot_id).add(r.observed_unix_ms);
  h.add(r.received_unix_ms).add(r.tile_version).add(r.points_in_tile).add(r.inlier_ratio).add(r.unexplained_ratio);
  h.add(r.free_space_violation_ratio).add(r.pose_disagreement_m).add(r.pose_std_m).add(r.author).add(r.detail_json);
}

Result<MapDigest> digest_map(StoreTransfer& store, const MapInfo& map, bool verify_blobs) {
  MapDigest d;
  d.name = map.name;
  FLEETMAP_ASSIGN_OR_RETURN(d.revision, store.store().current_revision(map.id));
  RowHasher h;
  h.add("map").add(map.id).add(map.name).add(map.frame).add(map.origin.lat_deg).add(map.origin.lon_deg);
  h.add(map.origin.alt_m).add(map.tile_size_m).add(map.quantization_m).add(map.created_unix_ms).add(map.description);
  h.add(d.revision);

  h.add("versions");
  std::optional<VersionCursor> after;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const auto page, store.scan_versions(map.id, after, kScanPage));
    for (const VersionRecord& r : page) {
      hash_version(h, r);
      d.blob_bytes += r.info.blob_bytes;
      if (verify_blobs) {
        FLEETMAP_ASSIGN_OR_RETURN(const TileBlob blob, store.store().read_version(map.id, r.info.key, r.info.version));
        if (sha256_hex(blob.bytes) != r.info.content_hash) {
          return DataLoss(std::string(store.backend()) + " map '" + map.name + "': version " +
                          std::to_string(r.info.version) + " of tile " + key_text(r.info.key) +
                          " does not hash to its content hash");
        }
      }
    }
    d.versions += page.size();
    if (page.size() < kScanPage) break;
    after = VersionCursor{page.back().info.key, page.back().info.version};
  }

  h.add("heads");
  std::optional<TileKey> after_key;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const auto page, store.scan_heads(map.id, after_key, kScanPage));
    for (const HeadRecord& r : page) h.add(r.key.ix).add(r.key.iy).add(r.version);
    d.heads += page.size();
    if (page.size() < kScanPage) break;
    after_key = page.back().key;
  }

  h.add("validity");
  after_key.reset();
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const auto page, store.scan_validity(map.id, after_key, kScanPage));
    for (const TileValidity& v : page) {
      h.add(v.key.ix).add(v.key.iy).add(v.score).add(v.flagged).add(v.evidence_json).add(v.updated_unix_ms);
    }
    d.validity += page.size();
    if (page.size() < kScanPage) break;
    after_key = page.back().key;
  }

  h.add("reports");
  std::int64_t after_id = 0;
  while (true) {
    FLEETMAP_ASSIGN_OR_RETURN(const auto page, store.store().list_reports(map.id, after_id, std::nullopt, kScanPage));
    for (const MismatchReport& r : page) hash_report(h, r);
    d.reports += page.size();
    if (page.size() < kScanPage) break;
    after_id = page.back().id;
  }
  d.sha256 = h.finish();
  return d;
}

void hash_token(RowHasher& h, const ApiToken& t) {
  h.add(t.id).add(t.name).add(to_string(t.role)).add(t.secret_sha256_hex).add(t.created_unix_ms).add(t.revoked_unix_ms);
}

// --- progress cursors as text ---

std::string version_cursor_text(const VersionCursor& c) {
  return std::to_string(c.key.ix) + "," + std::to_string(c.key.iy) + "," + std::to_string(c.version);
}
std::string key_cursor_text(TileKey k) { return std::to_string(k.ix) + "," + std::to_string(k.iy); }

// Up to three comma-separated integers; kDataLoss if the marker is not that.
Result<std::vector<std::int64_t>> parse_cursor(const std::string& text, std::size_t count, const std::string& stage) {
  std::vector<std::int64_t> out;
  const char* p = text.data();
  const char* end = p + text.size();
  while (out.size() < count) {
    std::int64_t v = 0;
    const auto [next, ec] = std::from_chars(p, end, v);
    if (ec != std::errc()) break;
    out.push_back(v);
    p = next;
    if (p == end || *p != ',') break;
    ++p;
  }
  if (out.size() != count || p != end) {
    return DataLoss("migration progress marker of stage '" + stage + "' is unreadable: '" + text + "'");
  }
  return out;
}

// One migration run's state: counts and the batch limit.
class Copier {
 public:
  Copier(StoreTransfer& from, StoreTransfer& to, const MigrationOptions& options)
      : from_(from), to_(to), options_(options) {}

  Status copy_tokens() {
    const std::string stage = "tokens";
    FLEETMAP_ASSIGN_OR_RETURN(const auto marker, resume_point(stage));
    std::int64_t after = 0;
    if (marker) {
      FLEETMAP_ASSIGN_OR_RETURN(const auto v, parse_cursor(*marker, 1, stage));
      after = v[0];
    }
    FLEETMAP_ASSIGN_OR_RETURN(const std::vector<ApiToken> tokens, from_.store().list_tokens());
    std::vector<ApiToken> batch;
    for (const ApiToken& t : tokens) {
      if (t.id <= after) continue;
      batch.push_back(t);
      if (batch.size() >= options_.batch_rows) FLEETMAP_RETURN_IF_ERROR(flush_tokens(batch, stage));
    }
    return flush_tokens(batch, stage);
  }

  Status copy_map(const MapInfo& source) {
    FLEETMAP_ASSIGN_OR_RETURN(const MapInfo dest, to_.import_map(source));
    log("map '" + source.name + "'");
    FLEETMAP_RETURN_IF_ERROR(copy_versions(source, dest.id));
    FLEETMAP_RETURN_IF_ERROR(copy_validity(source, dest.id));
    FLEETMAP_RETURN_IF_ERROR(copy_reports(source, dest.id));
    FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t revision, from_.store().current_revision(source.id));
    FLEETMAP_RETURN_IF_ERROR(
        to_.import_revision(dest.id, revision, {options_.job, "map/" + source.name + "/revision", "done"}));
    return Status::Ok();
  }

  MigrationReport& report() { return report_; }

 private:
  Status copy_versions(const MapInfo& source, MapId dest) {
    const std::string stage = "map/" + source.name + "/versions";
    FLEETMAP_ASSIGN_OR_RETURN(const auto marker, resume_point(stage));
    std::optional<VersionCursor> after;
    if (marker) {
      FLEETMAP_ASSIGN_OR_RETURN(const auto v, parse_cursor(*marker, 3, stage));
      after = VersionCursor{{static_cast<std::int32_t>(v[0]), static_cast<std::int32_t>(v[1])}, v[2]};
    }
    std::vector<VersionWithBlob> batch;
    std::size_t batch_bytes = 0;
    auto flush = [&]() -> Status {
      if (batch.empty()) return Status::Ok();
      const VersionCursor last{batch.back().record.info.key, batch.back().record.info.version};
      FLEETMAP_RETURN_IF_ERROR(to_.import_versions(dest, batch, {options_.job, stage, version_cursor_text(last)}));
      report_.versions += batch.size();
      report_.blob_bytes += batch_bytes;
      batch.clear();
      batch_bytes = 0;
      return count_batch();
    };
    while (true) {
      FLEETMAP_ASSIGN_OR_RETURN(const auto page, from_.scan_versions(source.id, after, options_.batch_rows));
      for (const VersionRecord& r : page) {
        FLEETMAP_ASSIGN_OR_RETURN(TileBlob blob, from_.store().read_version(source.id, r.info.key, r.info.version));
        if (!batch.empty() && batch_bytes + blob.bytes.size() > options_.batch_bytes) FLEETMAP_RETURN_IF_ERROR(flush());
        batch_bytes += blob.bytes.size();
        batch.push_back({r, std::move(blob.bytes)});
      }
      FLEETMAP_RETURN_IF_ERROR(flush());
      if (page.size() < options_.batch_rows) return Status::Ok();
      after = VersionCursor{page.back().info.key, page.back().info.version};
    }
  }

  Status copy_validity(const MapInfo& source, MapId dest) {
    const std::string stage = "map/" + source.name + "/validity";
    FLEETMAP_ASSIGN_OR_RETURN(const auto marker, resume_point(stage));
    std::optional<TileKey> after;
    if (marker) {
      FLEETMAP_ASSIGN_OR_RETURN(const auto v, parse_cursor(*marker, 2, stage));
      after = TileKey{static_cast<std::int32_t>(v[0]), static_cast<std::int32_t>(v[1])};
    }
    while (true) {
      FLEETMAP_ASSIGN_OR_RETURN(const auto page, from_.scan_validity(source.id, after, options_.batch_rows));
      if (page.empty()) return Status::Ok();
      FLEETMAP_RETURN_IF_ERROR(
          to_.import_validity(dest, page, {options_.job, stage, key_cursor_text(page.back().key)}));
      report_.validity += page.size();
      FLEETMAP_RETURN_IF_ERROR(count_batch());
      if (page.size() < options_.batch_rows) return Status::Ok();
      after = page.back().key;
    }
  }

  Status copy_reports(const MapInfo& source, MapId dest) {
    const std::string stage = "map/" + source.name + "/reports";
    FLEETMAP_ASSIGN_OR_RETURN(const auto marker, resume_point(stage));
    std::int64_t after = 0;
    if (marker) {
      FLEETMAP_ASSIGN_OR_RETURN(const auto v, parse_cursor(*marker, 1, stage));
      after = v[0];
    }
    while (true) {
      FLEETMAP_ASSIGN_OR_RETURN(const auto page,
                                from_.store().list_reports(source.id, after, std::nullopt, options_.batch_rows));
      if (page.empty()) return Status::Ok();
      FLEETMAP_RETURN_IF_ERROR(to_.import_reports(dest, page, {options_.job, stage, std::to_string(page.back().id)}));
      report_.reports += page.size();
      FLEETMAP_RETURN_IF_ERROR(count_batch());
      if (page.size() < options_.batch_rows) return Status::Ok();
      after = page.back().id;
    }
  }

  Status flush_tokens(std::vector<ApiToken>& batch, const std::string& stage) {
    if (batch.empty()) return Status::Ok();
    FLEETMAP_RETURN_IF_ERROR(to_.import_tokens(batch, {options_.job, stage, std::to_string(batch.back().id)}));
    report_.tokens += batch.size();
    batch.clear();
    return count_batch();
  }

  Result<std::optional<std::string>> resume_point(const std::string& stage) {
    FLEETMAP_ASSIGN_OR_RETURN(auto marker, to_.progress(options_.job, stage));
    if (marker) {
      ++report_.resumed_stages;
      log("resuming " + stage + " after " + *marker);
    }
    return marker;
  }

  Status count_batch() {
    ++report_.batches;
    if (options_.stop_after_batches > 0 && report_.batches >= options_.stop_after_batches) {
      return Aborted("stopped after " + std::to_string(report_.batches) +
                     " batches as asked (--stop-after-batches); run the same migration again to resume");
    }
    return Status::Ok();
  }

  void log(const std::string& line) const {
    if (options_.log) options_.log(line);
  }

  StoreTransfer& from_;
  StoreTransfer& to_;
  const MigrationOptions& options_;
  MigrationReport report_;
};

std::string describe_difference(const MapDigest& a, const MapDigest& b) {
  auto field = [](const char* name, std::uint64_t x, std::uint64_t y) {
    return std::string(name) + " " + std::to_string(x) + " vs " + std::to_string(y);
  };
  if (a.versions != b.versions) return field("versions", a.versions, b.versions);
  if (a.heads != b.heads) return field("heads", a.heads, b.heads);
  if (a.validity != b.validity) return field("validity rows", a.validity, b.validity);
  if (a.reports != b.reports) return field("reports", a.reports, b.reports);
  if (a.revision != b.revision) {
    return field("revision", static_cast<std::uint64_t>(a.revision), static_cast<std::uint64_t>(b.revision));
  }
  return "row content (sha256 " + a.sha256 + " vs " + b.sha256 + ")";
}

Status compare_digests(const StoreDigest& source, const StoreDigest& dest) {
  if (source.sha256 == dest.sha256) return Status::Ok();
  const std::string prefix = "verification failed: source and destination differ in ";
  if (source.tokens != dest.tokens || source.tokens_sha256 != dest.tokens_sha256) {
    return DataLoss(prefix + "API tokens (" + std::to_string(source.tokens) + " vs " + std::to_string(dest.tokens) +
                    ")");
  }
  if (source.maps.size() != dest.maps.size()) {
    return DataLoss(prefix + "their number of maps (" + std::to_string(source.maps.size()) + " vs " +
                    std::to_string(dest.maps.size()) + ")");
  }
  for (std::size_t i = 0; i < source.maps.size(); ++i) {
    const MapDigest& a = source.maps[i];
    const MapDigest& b = dest.maps[i];
    if (a.name != b.name) return DataLoss(prefix + "map names ('" + a.name + "' vs '" + b.name + "')");
    if (a.sha256 != b.sha256) return DataLoss(prefix + "map '" + a.name + "': " + describe_difference(a, b));
  }
  return DataLoss(prefix + "their digests");
}

}  // namespace

Result<StoreDigest> digest_store(StoreTransfer& store, bool verify_blobs) {
  StoreDigest out;
  RowHasher tokens;
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<ApiToken> list, store.store().list_tokens());
  for (const ApiToken& t : list) hash_token(tokens, t);
  out.tokens = list.size();
  out.tokens_sha256 = tokens.finish();
  RowHasher all;
  all.add(out.tokens).add(out.tokens_sha256);
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<MapInfo> maps, store.store().list_maps());
  for (const MapInfo& m : maps) {
    FLEETMAP_ASSIGN_OR_RETURN(MapDigest d, digest_map(store, m, verify_blobs));
    all.add(d.name).add(d.sha256);
    out.maps.push_back(std::move(d));
  }
  out.sha256 = all.finish();
  return out;
}

Result<MigrationReport> migrate_store(StoreTransfer& from, StoreTransfer& to, const MigrationOptions& options) {
  if (options.job.empty()) return InvalidArgument("migration job name must not be empty");
  if (options.batch_rows < 1) return InvalidArgument("batch_rows must be at least 1");
  if (options.batch_bytes < 1) return InvalidArgument("batch_bytes must be at least 1");
  FLEETMAP_RETURN_IF_ERROR(to.prepare_destination());
  Copier copier(from, to, options);
  FLEETMAP_RETURN_IF_ERROR(copier.copy_tokens());
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<MapInfo> maps, from.store().list_maps());
  for (const MapInfo& m : maps) FLEETMAP_RETURN_IF_ERROR(copier.copy_map(m));
  if (options.log) options.log("verifying");
  MigrationReport& report = copier.report();
  FLEETMAP_ASSIGN_OR_RETURN(report.source, digest_store(from, /*verify_blobs=*/false));
  FLEETMAP_ASSIGN_OR_RETURN(report.destination, digest_store(to, options.verify_blobs));
  FLEETMAP_RETURN_IF_ERROR(compare_digests(report.source, report.destination));
  FLEETMAP_RETURN_IF_ERROR(to.clear_progress(options.job));
  return std::move(report);
}

}  // namespace fleetmap
