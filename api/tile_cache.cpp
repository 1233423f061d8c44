#include "api/tile_cache.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "api/json_io.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap::api {

namespace fs = std::filesystem;

// ---------------------------------------------------------------- memory LRU

std::size_t MemoryTileCache::cost_bytes(const LoadedTile& tile) {
  return sizeof(LoadedTile) + tile.cloud.points.size() * sizeof(TilePoint) + tile.info.message.size() +
         tile.info.evidence_json.size() + tile.info.author.size();
}

std::optional<CachedTile> MemoryTileCache::get(TileKey key) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = index_.find(key);
  if (it == index_.end()) return std::nullopt;
  lru_.splice(lru_.begin(), lru_, it->second);
  return it->second->value;
}

void MemoryTileCache::put(TileKey key, std::shared_ptr<const LoadedTile> tile, SteadyTime validated) {
  const std::size_t cost = cost_bytes(*tile);
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = index_.find(key);
  if (it != index_.end()) {
    bytes_ -= it->second->bytes;
    lru_.erase(it->second);
    index_.erase(it);
  }
  lru_.push_front(Entry{key, CachedTile{std::move(tile), validated}, cost});
  index_[key] = lru_.begin();
  bytes_ += cost;
  evict_locked();
}

void MemoryTileCache::mark_validated(TileKey key, SteadyTime validated) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = index_.find(key);
  if (it != index_.end()) it->second->value.validated = validated;
}

void MemoryTileCache::erase(TileKey key) {
  std::lock_guard<std::mutex> lock(mutex_);
  const auto it = index_.find(key);
  if (it == index_.end()) return;
  bytes_ -= it->second->bytes;
  lru_.erase(it->second);
  index_.erase(it);
}

void MemoryTileCache::evict_locked() {
  // Keep at least the entry just inserted, even when it alone exceeds the budget.
  while (bytes_ > max_bytes_ && lru_.size() > 1) {
    const Entry& victim = lru_.back();
    bytes_ -= victim.bytes;
    index_.erase(victim.key);
    lru_.pop_back();
  }
}

std::size_t MemoryTileCache::bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return bytes_;
}

std::size_t MemoryTileCache::size() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return lru_.size();
}

std::vector<TileKey> MemoryTileCache::keys() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<TileKey> out;
  out.reserve(lru_.size());
  for (const Entry& e : lru_) out.push_back(e.key);
  return out;
}

// ---------------------------------------------------------------- disk cache

namespace {

bool is_hex_hash(const std::string& h) {
  if (h.size() != 64) return false;
  for (const char c : h) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

bool is_safe_map_name(const std::string& name) {
  if (name.empty() || name.size() > 128 || name == "." || name == "..") return false;
  for (const char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '_' || c == '-';
    if (!ok) return false;
  }
  return true;
}

Result<std::string> read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return NotFound("no cached file " + path);
  std::ostringstream ss;
  ss << in.rdbuf();
  if (in.bad()) return DataLoss("cannot read " + path);
  return ss.str();
}

}  // namespace

Result<std::unique_ptr<DiskTileCache>> DiskTileCache::open(const std::string& dir) {
  std::error_code ec;
  fs::create_directories(fs::path(dir) / "blobs", ec);
  if (ec) return Unavailable("cannot create cache directory '" + dir + "': " + ec.message());
  fs::create_directories(fs::path(dir) / "maps", ec);
  if (ec) return Unavailable("cannot create cache directory '" + dir + "': " + ec.message());
  return std::unique_ptr<DiskTileCache>(new DiskTileCache(dir));
}

std::string DiskTileCache::blob_path(const std::string& h) const {
  return (fs::path(dir_) / "blobs" / h.substr(0, 2) / h).string();
}

std::string DiskTileCache::head_path(const std::string& map, TileKey key) const {
  return (fs::path(dir_) / "maps" / map / "heads" / (std::to_string(key.ix) + "_" + std::to_string(key.iy) + ".json"))
      .string();
}

Status DiskTileCache::write_atomically(const std::string& path, const std::string& bytes) {
  std::error_code ec;
  fs::create_directories(fs::path(path).parent_path(), ec);
  if (ec) return Unavailable("cannot create " + fs::path(path).parent_path().string() + ": " + ec.message());
  std::uint64_t n = 0;
  {
    std::lock_guard<std::mutex> lock(tmp_mutex_);
    n = ++tmp_counter_;
  }
  const std::string tmp = path + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(n);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) return Unavailable("cannot create " + tmp + ": " + std::strerror(errno));
  std::size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t w = ::write(fd, bytes.data() + written, bytes.size() - written);
    if (w < 0) {
      if (errno == EINTR) continue;
      const std::string err = std::strerror(errno);
      ::close(fd);
      ::unlink(tmp.c_str());
      return Unavailable("cannot write " + tmp + ": " + err);
    }
    written += static_cast<std::size_t>(w);
  }
  // Data reaches the disk before the name does: after a crash the new name
  // never points at missing bytes.
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    ::unlink(tmp.c_str());
    return Unavailable("cannot flush " + tmp);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string err = std::strerror(errno);
    ::unlink(tmp.c_str());
    return Unavailable("cannot rename " + tmp + ": " + err);
  }
  return Status::Ok();
}

Status DiskTileCache::put_blob(const std::string& content_hash, const std::string& bytes) {
  if (!is_hex_hash(content_hash)) return InvalidArgument("content hash must be 64 lowercase hex digits");
  if (sha256_hex(bytes) != content_hash) return DataLoss("blob does not hash to " + content_hash);
  if (has_blob(content_hash)) return Status::Ok();  // content-addressed: already there
  return write_atomically(blob_path(content_hash), bytes);
}

bool DiskTileCache::has_blob(const std::string& content_hash) const {
  if (!is_hex_hash(content_hash)) return false;
  std::error_code ec;
  return fs::exists(blob_path(content_hash), ec);
}

Result<std::string> DiskTileCache::get_blob(const std::string& content_hash) {
  if (!is_hex_hash(content_hash)) return InvalidArgument("content hash must be 64 lowercase hex digits");
  const std::string path = blob_path(content_hash);
  FLEETMAP_ASSIGN_OR_RETURN(std::string bytes, read_file(path));
  if (sha256_hex(bytes) != content_hash) {
    std::error_code ec;
    fs::remove(path, ec);
    return DataLoss("cached blob " + content_hash + " is corrupt; removed");
  }
  return bytes;
}

Status DiskTileCache::put_head(const std::string& map, const CachedHead& head) {
  if (!is_safe_map_name(map)) return InvalidArgument("unsafe map name for a cache path");
  nlohmann::json j = {{"head", to_json(head.info)},
                      {"validity", head.validity ? to_json(*head.validity) : nlohmann::json(nullptr)}};
  return write_atomically(head_path(map, head.info.key), dump_json(j));
}

Result<CachedHead> DiskTileCache::get_head(const std::string& map, TileKey key) {
  if (!is_safe_map_name(map)) return InvalidArgument("unsafe map name for a cache path");
  FLEETMAP_ASSIGN_OR_RETURN(const std::string text, read_file(head_path(map, key)));
  auto j = parse_json(text);
  if (!j.ok() || !j->is_object() || !j->contains("head")) return DataLoss("corrupt cached head for a tile");
  CachedHead head;
  FLEETMAP_ASSIGN_OR_RETURN(head.info, version_info_from_json((*j)["head"]));
  if (!(*j)["validity"].is_null()) {
    FLEETMAP_ASSIGN_OR_RETURN(TileValidity v, validity_from_json((*j)["validity"]));
    head.validity = v;
  }
  return head;
}

Status DiskTileCache::erase_head(const std::string& map, TileKey key) {
  if (!is_safe_map_name(map)) return InvalidArgument("unsafe map name for a cache path");
  std::error_code ec;
  fs::remove(head_path(map, key), ec);
  return Status::Ok();
}

std::vector<TileKey> DiskTileCache::head_keys(const std::string& map) const {
  std::vector<TileKey> keys;
  if (!is_safe_map_name(map)) return keys;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(fs::path(dir_) / "maps" / map / "heads", ec)) {
    const std::string name = entry.path().filename().string();
    if (entry.path().extension() != ".json") continue;
    int ix = 0, iy = 0;
    char tail[8] = {};
    if (std::sscanf(name.c_str(), "%d_%d%7s", &ix, &iy, tail) == 3 && std::strcmp(tail, ".json") == 0) {
      keys.push_back({ix, iy});
    }
  }
  return keys;
}

Status DiskTileCache::put_map(const MapInfo& info) {
  if (!is_safe_map_name(info.name)) return InvalidArgument("unsafe map name for a cache path");
  return write_atomically((fs::path(dir_) / "maps" / info.name / "map.json").string(), dump_json(to_json(info)));
}

Result<MapInfo> DiskTileCache::get_map(const std::string& name) {
  if (!is_safe_map_name(name)) return InvalidArgument("unsafe map name for a cache path");
  FLEETMAP_ASSIGN_OR_RETURN(const std::string text, read_file((fs::path(dir_) / "maps" / name / "map.json").string()));
  FLEETMAP_ASSIGN_OR_RETURN(const nlohmann::json j, parse_json(text));
  return map_info_from_json(j);
}

}  // namespace fleetmap::api
