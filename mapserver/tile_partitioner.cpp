#include "mapserver/tile_partitioner.hpp"

#include <signal.h>
#include <tbb/parallel_sort.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <queue>
#include <system_error>

namespace fleetmap {

namespace {

TileKey unpack_key(std::uint64_t packed) {
  TileKey k;
  k.ix = static_cast<std::int32_t>(static_cast<std::uint32_t>(packed >> 32) ^ 0x80000000u);
  k.iy = static_cast<std::int32_t>(static_cast<std::uint32_t>(packed & 0xffffffffu) ^ 0x80000000u);
  return k;
}

struct FileCloser {
  void operator()(std::FILE* f) const {
    if (f != nullptr) std::fclose(f);
  }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

constexpr const char* kSpillPrefix = "fleetmap-partition-";

std::filesystem::path spill_base(const PartitionerSettings& settings, std::error_code& ec) {
  return settings.temp_dir.empty() ? std::filesystem::temp_directory_path(ec)
                                   : std::filesystem::path(settings.temp_dir);
}

}  // namespace

std::size_t remove_stale_spill_dirs(const std::string& base_dir) {
  std::size_t removed = 0;
  std::error_code ec;
  for (std::filesystem::directory_iterator it(base_dir, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(kSpillPrefix, 0) != 0) continue;
    // fleetmap-partition-<pid>-XXXXXX; a name without a pid is not ours to judge.
    const std::string rest = name.substr(std::strlen(kSpillPrefix));
    const std::size_t dash = rest.find('-');
    if (dash == std::string::npos || dash == 0 || dash > 10) continue;
    if (rest.find_first_not_of("0123456789") != dash) continue;
    const long pid = std::stol(rest.substr(0, dash));
    if (pid <= 0 || pid == static_cast<long>(::getpid())) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // alive (or not ours to signal)
    std::error_code remove_ec;
    if (std::filesystem::remove_all(it->path(), remove_ec) > 0 && !remove_ec) ++removed;
  }
  return removed;
}

// Buffered sequential reader of one sorted run file.
class TilePartitioner::RunReader {
 public:
  static Result<std::unique_ptr<RunReader>> open(const std::string& path, std::size_t buffer_records) {
    std::unique_ptr<RunReader> r(new RunReader());
    r->file_.reset(std::fopen(path.c_str(), "rb"));
    if (!r->file_) return Internal("cannot reopen spill run '" + path + "': " + std::strerror(errno));
    r->path_ = path;
    r->buffer_.resize(std::max<std::size_t>(buffer_records, 1));
    FLEETMAP_RETURN_IF_ERROR(r->refill());
    return r;
  }
  bool done() const { return pos_ == len_; }
  const Record& head() const { return buffer_[pos_]; }
  Status advance() {
    ++pos_;
    return pos_ == len_ ? refill() : Status::Ok();
  }

 private:
  RunReader() = default;
  Status refill() {
    pos_ = 0;
    len_ = std::fread(buffer_.data(), sizeof(Record), buffer_.size(), file_.get());
    if (len_ == 0 && std::ferror(file_.get())) return Internal("read error in spill run '" + path_ + "'");
    return Status::Ok();
  }
  File file_;
  std::string path_;
  std::vector<Record> buffer_;
  std::size_t pos_ = 0, len_ = 0;
};

Result<std::unique_ptr<TilePartitioner>> TilePartitioner::create(const TileGrid& grid,
                                                                 const PartitionerSettings& settings) {
  const std::size_t capacity = settings.memory_budget_bytes / kRecordBytes;
  if (capacity < 64) return InvalidArgument("partitioner memory budget must hold at least 64 points");
  if (settings.max_merge_fan_in < 2) return InvalidArgument("partitioner merge fan-in must be at least 2");
  if (settings.memory_budget_bytes > kMaxMemoryBudgetBytes) {
    return InvalidArgument("partitioner memory budget of " + std::to_string(settings.memory_budget_bytes >> 20) +
                           " MiB is over the limit of " + std::to_string(kMaxMemoryBudgetBytes >> 20) + " MiB");
  }
  // Spill directories of imports that were killed before their destructor ran.
  std::error_code ec;
  const std::filesystem::path base = spill_base(settings, ec);
  if (!ec) remove_stale_spill_dirs(base.string());
  std::unique_ptr<TilePartitioner> p(new TilePartitioner(grid, settings));
  p->buffer_.reserve(capacity);
  p->stats_.buffer_capacity_points = capacity;
  return p;
}

TilePartitioner::~TilePartitioner() {
  if (!dir_.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
}

std::string TilePartitioner::run_path(std::uint64_t n) const { return dir_ + "/run-" + std::to_string(n) + ".bin"; }

Status TilePartitioner::add(const SourcePoint* points, std::size_t n) {
  if (visited_) return FailedPrecondition("TilePartitioner: add after for_each_tile");
  const std::size_t capacity = stats_.buffer_capacity_points;
  for (std::size_t i = 0; i < n; ++i) {
    const SourcePoint& p = points[i];
    const std::optional<TileKey> key = grid_.key_of(p.x, p.y);
    if (!key) {
      return OutOfRange("point (" + std::to_string(p.x) + ", " + std::to_string(p.y) +
                        ") lies outside the representable tile grid");
    }
    // Tile-relative in double, then float: millimetres survive any distance.
    const Eigen::Vector3d o = grid_.origin(*key);
    buffer_.push_back(Record{key->packed(), static_cast<float>(p.x - o.x()), static_cast<float>(p.y - o.y()),
                             static_cast<float>(p.z), p.intensity});
    if (buffer_.size() == capacity) FLEETMAP_RETURN_IF_ERROR(spill());
  }
  stats_.points += n;
  return Status::Ok();
}

Status TilePartitioner::spill() {
  if (buffer_.empty()) return Status::Ok();
  if (dir_.empty()) {
    std::error_code ec;
    const std::filesystem::path base = spill_base(settings_, ec);
    if (ec) return Internal("no temporary directory: " + ec.message());
    // The owner's pid in the name lets the next import remove it if this
    // process is killed (remove_stale_spill_dirs).
    std::string templ = (base / (kSpillPrefix + std::to_string(::getpid()) + "-XXXXXX")).string();
    if (::mkdtemp(templ.data()) == nullptr) {
      return Internal("cannot create a spill directory under '" + base.string() + "': " + std::strerror(errno));
    }
    dir_ = templ;
  }
  tbb::parallel_sort(buffer_.begin(), buffer_.end(), [](const Record& a, const Record& b) { return a.key < b.key; });
  const std::string path = run_path(next_run_++);
  File f(std::fopen(path.c_str(), "wb"));
  if (!f) return Internal("cannot create spill run '" + path + "': " + std::strerror(errno));
  if (std::fwrite(buffer_.data(), sizeof(Record), buffer_.size(), f.get()) != buffer_.size() ||
      std::fflush(f.get()) != 0) {
    return ResourceExhausted("writing spill run '" + path + "' failed (disk full?): " + std::strerror(errno));
  }
  runs_.push_back(path);
  stats_.runs_spilled += 1;
  stats_.bytes_spilled += buffer_.size() * sizeof(Record);
  buffer_.clear();
  return Status::Ok();
}

namespace {

struct HeapItem {
  std::uint64_t key;
  std::size_t reader;
  bool operator>(const HeapItem& o) const { return key > o.key || (key == o.key && reader > o.reader); }
};

}  // namespace

Result<std::string> TilePartitioner::merge_to_file(const std::vector<std::string>& runs) {
  const std::size_t per_reader = stats_.buffer_capacity_points / (runs.size() + 1);
  std::vector<std::unique_ptr<RunReader>> readers;
  std::priority_queue<HeapItem, std::vector<HeapItem>, std::greater<HeapItem>> heap;
  for (const std::string& path : runs) {
    FLEETMAP_ASSIGN_OR_RETURN(auto reader, RunReader::open(path, per_reader));
    if (!reader->done()) heap.push({reader->head().key, readers.size()});
    readers.push_back(std::move(reader));
  }
  const std::string out_path = run_path(next_run_++);
  File out(std::fopen(out_path.c_str(), "wb"));
  if (!out) return Internal("cannot create merged run '" + out_path + "': " + std::strerror(errno));
  std::vector<Record> out_buffer;
  out_buffer.reserve(std::max<std::size_t>(per_reader, 1));
  auto flush = [&]() -> Status {
    if (std::fwrite(out_buffer.data(), sizeof(Record), out_buffer.size(), out.get()) != out_buffer.size()) {
      return ResourceExhausted("writing merged run '" + out_path + "' failed (disk full?)");
    }
    stats_.bytes_spilled += out_buffer.size() * sizeof(Record);
    out_buffer.clear();
    return Status::Ok();
  };
  while (!heap.empty()) {
    const HeapItem top = heap.top();
    heap.pop();
    RunReader& r = *readers[top.reader];
    out_buffer.push_back(r.head());
    if (out_buffer.size() == out_buffer.capacity()) FLEETMAP_RETURN_IF_ERROR(flush());
    FLEETMAP_RETURN_IF_ERROR(r.advance());
    if (!r.done()) heap.push({r.head().key, top.reader});
  }
  FLEETMAP_RETURN_IF_ERROR(flush());
  if (std::fflush(out.get()) != 0) return ResourceExhausted("writing merged run '" + out_path + "' failed");
  readers.clear();
  for (const std::string& path : runs) std::remove(path.c_str());
  return out_path;
}

Status TilePartitioner::merge_and_visit(const std::vector<std::string>& runs, const TileVisitor& visit) {
  const std::size_t per_reader = stats_.buffer_capacity_points / std::max<std::size_t>(runs.size(), 1);
  std::vector<std::unique_ptr<RunReader>> readers;
  std::priority_queue<HeapItem, std::vector<HeapItem>, std::greater<HeapItem>> heap;
  for (const std::string& path : runs) {
    FLEETMAP_ASSIGN_OR_RETURN(auto reader, RunReader::open(path, per_reader));
    if (!reader->done()) heap.push({reader->head().key, readers.size()});
    readers.push_back(std::move(reader));
  }
  while (!heap.empty()) {
    const std::uint64_t key = heap.top().key;
    tile_.clear();
    // Every run holds this tile's records contiguously: drain each run whose
    // head is this key, then move on to the next smallest key.
    while (!heap.empty() && heap.top().key == key) {
      const std::size_t index = heap.top().reader;
      heap.pop();
      RunReader& r = *readers[index];
      while (!r.done() && r.head().key == key) {
        const Record& rec = r.head();
        tile_.push_back(TilePoint{rec.x, rec.y, rec.z, rec.intensity});
        FLEETMAP_RETURN_IF_ERROR(r.advance());
      }
      if (!r.done()) heap.push({r.head().key, index});
    }
    stats_.tiles += 1;
    stats_.largest_tile_points = std::max<std::uint64_t>(stats_.largest_tile_points, tile_.size());
    FLEETMAP_RETURN_IF_ERROR(visit(unpack_key(key), tile_));
  }
  return Status::Ok();
}

Status TilePartitioner::for_each_tile(const TileVisitor& visit) {
  if (visited_) return FailedPrecondition("TilePartitioner: for_each_tile called twice");
  visited_ = true;

  if (runs_.empty()) {
    // Everything fit the budget: sort in place, no files.
    tbb::parallel_sort(buffer_.begin(), buffer_.end(), [](const Record& a, const Record& b) { return a.key < b.key; });
    std::size_t i = 0;
    while (i < buffer_.size()) {
      const std::uint64_t key = buffer_[i].key;
      tile_.clear();
      for (; i < buffer_.size() && buffer_[i].key == key; ++i) {
        const Record& rec = buffer_[i];
        tile_.push_back(TilePoint{rec.x, rec.y, rec.z, rec.intensity});
      }
      stats_.tiles += 1;
      stats_.largest_tile_points = std::max<std::uint64_t>(stats_.largest_tile_points, tile_.size());
      FLEETMAP_RETURN_IF_ERROR(visit(unpack_key(key), tile_));
    }
    return Status::Ok();
  }

  FLEETMAP_RETURN_IF_ERROR(spill());
  std::vector<Record>().swap(buffer_);  // the merge buffers take its place in the budget
  while (runs_.size() > settings_.max_merge_fan_in) {
    std::vector<std::string> next;
    for (std::size_t i = 0; i < runs_.size(); i += settings_.max_merge_fan_in) {
      const std::size_t end = std::min(runs_.size(), i + settings_.max_merge_fan_in);
      const std::vector<std::string> group(runs_.begin() + static_cast<std::ptrdiff_t>(i),
                                           runs_.begin() + static_cast<std::ptrdiff_t>(end));
      if (group.size() == 1) {
        next.push_back(group[0]);
        continue;
      }
      FLEETMAP_ASSIGN_OR_RETURN(std::string merged, merge_to_file(group));
      next.push_back(merged);
    }
    runs_ = std::move(next);
    stats_.merge_passes += 1;
  }
  return merge_and_visit(runs_, visit);
}

}  // namespace fleetmap
