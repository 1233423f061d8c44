// Helper process for the crash test (crash_test.cpp): commits an endless
// stream of tiles to a store and reports each acknowledged commit on stdout
// as "ack <ix> <iy> <version> <content_hash>" the moment the store returned
// OK, so that a parent killing it with SIGKILL knows exactly what was
// acknowledged. Every 7th step commits a batch of 3 tiles, acknowledged after
// finish(). Exits 2 with a message on stderr if a commit fails.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "storage/sqlite_tile_store.hpp"
#include "storage/tile_codec.hpp"

namespace {

using namespace fleetmap;

void write_all(const std::string& line) {
  std::size_t done = 0;
  while (done < line.size()) {
    const ssize_t n = ::write(STDOUT_FILENO, line.data() + done, line.size() - done);
    if (n <= 0) std::exit(3);  // the parent went away
    done += static_cast<std::size_t>(n);
  }
}

std::string ack(const TileVersionInfo& v) {
  return "ack " + std::to_string(v.key.ix) + " " + std::to_string(v.key.iy) + " " + std::to_string(v.version) + " " +
         v.content_hash + "\n";
}

CommitRequest request_for(TileStore& store, MapId map, std::int64_t step) {
  const TileKey key{static_cast<std::int32_t>(step % 13), static_cast<std::int32_t>(step % 5)};
  TileCloud cloud;
  cloud.key = key;
  for (int i = 0; i < 64; ++i) {
    const float f = static_cast<float>((step * 131 + i * 17) % 20000) * 0.001f;
    cloud.points.push_back({f, 20.0f - f, static_cast<float>(i) * 0.01f, 0.0f});
  }
  CommitRequest r;
  r.key = key;
  auto head = store.head(map, key);
  if (head.ok()) r.based_on_version = head->version;
  r.blob = encode_tile(cloud).value();
  r.point_count = cloud.points.size();
  r.author = "crash-writer";
  r.message = "step " + std::to_string(step);
  return r;
}

[[noreturn]] void fail(const Status& status) {
  std::fprintf(stderr, "crash_writer: %s\n", status.to_string().c_str());
  std::exit(2);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s DB\n", argv[0]);
    return 1;
  }
  SqliteStoreOptions options;
  options.path = argv[1];
  auto store = SqliteTileStore::open(options);
  if (!store.ok()) fail(store.status());
  auto map = (*store)->map_info("crash");
  if (!map.ok()) {
    MapInfo info;
    info.name = "crash";
    map = (*store)->create_map(info);
    if (!map.ok()) fail(map.status());
  }
  const MapId id = map->id;
  for (std::int64_t step = 0;; ++step) {
    if (step % 7 == 6) {
      auto batch = (*store)->begin_batch(id);
      if (!batch.ok()) fail(batch.status());
      std::string acks;
      for (int k = 0; k < 3; ++k) {
        // Distinct keys per batch (request_for reads heads outside the batch).
        auto r = (*batch)->commit(request_for(**store, id, step * 1000 + k * 5 + 1));
        if (!r.ok()) fail(r.status());
        acks += ack(*r);
      }
      Status finished = (*batch)->finish();
      if (!finished.ok()) fail(finished);
      write_all(acks);
    } else {
      auto r = (*store)->commit(id, request_for(**store, id, step));
      if (!r.ok()) fail(r.status());
      write_all(ack(*r));
    }
  }
}
