#include "api/blob_cache.hpp"

namespace fleetmap::api {
namespace {

std::int64_t steady_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

std::int64_t to_ns(std::chrono::milliseconds ms) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(ms).count();
}

}  // namespace

std::size_t BlobCache::MetaKeyHash::operator()(const MetaKey& k) const {
  // 64-bit mix of the four fields (boost::hash_combine's constant).
  std::uint64_t h = static_cast<std::uint64_t>(k.map);
  const auto mix = [&h](std::uint64_t v) { h ^= v + 0x9e3779b97f4a7c15ull + (h << 6) + (h >> 2); };
  mix(static_cast<std::uint32_t>(k.key.ix));
  mix(static_cast<std::uint32_t>(k.key.iy));
  mix(static_cast<std::uint64_t>(k.version));
  return static_cast<std::size_t>(h);
}

BlobCache::BlobCache(TileStore& store, BlobCacheSettings settings) : store_(store), settings_(settings) {}

BlobCache::~BlobCache() = default;

Result<std::shared_ptr<const TileMetadata>> BlobCache::head(MapId map, TileKey key) { return metadata(map, key, 0); }

Result<std::shared_ptr<const TileMetadata>> BlobCache::version(MapId map, TileKey key, std::int64_t version) {
  // Versions count from 1; 0 is the head's slot in the table, so never ask the store for it here.
  if (version < 1) return NotFound("tile " + std::to_string(key.ix) + "," + std::to_string(key.iy) +
                                   " has no version " + std::to_string(version));
  return metadata(map, key, version);
}

Result<std::shared_ptr<const TileMetadata>> BlobCache::metadata(MapId map, TileKey key, std::int64_t version) {
  const std::int64_t now_ns = steady_now_ns();
  maybe_poll_revisions(now_ns);
  const MetaKey k{map, key, version};
  const std::int64_t ttl_ns = to_ns(settings_.metadata_ttl);
  {
    const std::uint64_t generation = generation_.load(std::memory_order_acquire);
    std::shared_lock<std::shared_mutex> lock(meta_mutex_);
    const auto it = meta_.find(k);
    if (it != meta_.end() && it->second.generation == generation && now_ns - it->second.filled_ns < ttl_ns) {
      metadata_hits_.fetch_add(1, std::memory_order_relaxed);
      return it->second.value;
    }
  }
  metadata_misses_.fetch_add(1, std::memory_order_relaxed);

  // A map seen for the first time gets its revision baseline before any of
  // its rows is cached, so that the poll has something to compare against.
  {
    std::lock_guard<std::mutex> lock(poll_mutex_);
    if (revisions_.count(map) == 0) {
      FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t revision, store_.current_revision(map));
      revisions_.emplace(map, revision);
    }
  }
  // Read the generation before the store: a write that lands after this read
  // bumps it, and the row filled here is then never trusted.
  const std::uint64_t generation = generation_.load(std::memory_order_acquire);
  const std::int64_t filled_ns = steady_now_ns();
  auto info = version == 0 ? store_.head(map, key) : store_.version_info(map, key, version);
  if (!info.ok()) return info.status();
  auto entry = std::make_shared<TileMetadata>();
  entry->info = std::move(*info);
  auto validity = store_.validity(map, key);
  if (validity.ok()) {
    entry->validity = std::move(*validity);
  } else if (validity.status().code() != StatusCode::kNotFound) {
    return validity.status();
  }
  std::shared_ptr<const TileMetadata> value = std::move(entry);
  {
    std::unique_lock<std::shared_mutex> lock(meta_mutex_);
    // Rows are small; past the bound start over rather than track recency.
    if (meta_.size() >= settings_.max_metadata_entries && meta_.count(k) == 0) meta_.clear();
    meta_[k] = MetaEntry{value, generation, filled_ns};
  }
  return value;
}

void BlobCache::maybe_poll_revisions(std::int64_t now_ns) {
  std::int64_t next = next_poll_ns_.load(std::memory_order_relaxed);
  if (now_ns < next) return;
  // One thread polls; the others go on with what they have (within the bound).
  if (!next_poll_ns_.compare_exchange_strong(next, now_ns + to_ns(settings_.revision_poll),
                                             std::memory_order_acq_rel)) {
    return;
  }
  std::unique_lock<std::mutex> lock(poll_mutex_, std::try_to_lock);
  if (!lock.owns_lock()) return;
  bool changed = false;
  for (auto& [id, revision] : revisions_) {
    auto now_revision = store_.current_revision(id);
    if (!now_revision.ok()) {
      changed = true;  // a map we cannot check any more: trust nothing cached
      continue;
    }
    if (*now_revision != revision) {
      revision = *now_revision;
      changed = true;
    }
  }
  if (changed) generation_.fetch_add(1, std::memory_order_acq_rel);
}

void BlobCache::invalidate_metadata() { generation_.fetch_add(1, std::memory_order_acq_rel); }

Result<std::shared_ptr<const std::string>> BlobCache::bytes(MapId map, const TileVersionInfo& info) {
  if (settings_.max_bytes > 0) {
    std::shared_lock<std::shared_mutex> lock(blob_mutex_);
    const auto it = blobs_.find(info.content_hash);
    if (it != blobs_.end()) {
      it->second.referenced.store(true, std::memory_order_relaxed);
      blob_hits_.fetch_add(1, std::memory_order_relaxed);
      return it->second.bytes;
    }
  }
  blob_misses_.fetch_add(1, std::memory_order_relaxed);
  auto blob = store_.read_version(map, info.key, info.version);
  if (!blob.ok()) return blob.status();
  if (blob->info.content_hash != info.content_hash) {
    // A version's bytes never change: this means the store was rewritten underneath.
    return DataLoss("tile " + std::to_string(info.key.ix) + "," + std::to_string(info.key.iy) + " version " +
                    std::to_string(info.version) + " changed content while the server ran");
  }
  auto bytes = std::make_shared<const std::string>(std::move(blob->bytes));
  if (settings_.max_bytes > 0) insert_bytes(info.content_hash, bytes);
  return bytes;
}

void BlobCache::insert_bytes(const std::string& hash, std::shared_ptr<const std::string> bytes) {
  const std::size_t size = bytes->size();
  if (size > settings_.max_bytes) return;  // would evict everything and still not fit
  std::unique_lock<std::shared_mutex> lock(blob_mutex_);
  if (blobs_.count(hash) != 0) return;  // another thread filled it meanwhile
  // CLOCK: a referenced entry at the hand loses its bit and goes round once
  // more; an unreferenced one is evicted. Every entry is passed at most twice.
  while (blob_bytes_ + size > settings_.max_bytes && !clock_.empty()) {
    std::string victim = std::move(clock_.front());
    clock_.pop_front();
    const auto it = blobs_.find(victim);
    if (it->second.referenced.load(std::memory_order_relaxed)) {
      it->second.referenced.store(false, std::memory_order_relaxed);
      clock_.push_back(std::move(victim));
      continue;
    }
    blob_bytes_ -= it->second.bytes->size();
    blobs_.erase(it);
    blob_evictions_.fetch_add(1, std::memory_order_relaxed);
  }
  BlobEntry& entry = blobs_[hash];
  entry.bytes = std::move(bytes);
  clock_.push_back(hash);
  blob_bytes_ += size;
}

BlobCacheStats BlobCache::stats() const {
  BlobCacheStats s;
  s.metadata_hits = metadata_hits_.load(std::memory_order_relaxed);
  s.metadata_misses = metadata_misses_.load(std::memory_order_relaxed);
  s.blob_hits = blob_hits_.load(std::memory_order_relaxed);
  s.blob_misses = blob_misses_.load(std::memory_order_relaxed);
  s.blob_evictions = blob_evictions_.load(std::memory_order_relaxed);
  s.generation = generation_.load(std::memory_order_relaxed);
  std::shared_lock<std::shared_mutex> lock(blob_mutex_);
  s.blob_bytes = blob_bytes_;
  s.blob_entries = blobs_.size();
  return s;
}

}  // namespace fleetmap::api
