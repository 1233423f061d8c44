// window_bench: do tile queries, windows and the change feed cost what they
// touch, not what the map holds? The same queries on several maps side by
// side (a district and a city), each through the store API and through HTTP.
//
//   window_bench --store DB_OR_URI:MAP [--store ...] [--queries N] [--radius M] [--no-http]
//
// Per map, N queries each, at random places inside the map's extent (seeded,
// the same sequence on every map relative to its extent):
//   window (store)   api::heads_in_disk, the server's window query, on the store
//   tile head        TileStore::head of a random stored tile
//   blob read        TileStore::read_head of a random stored tile (bytes grow
//                    with the tile's points, not the map's)
//   change feed      TileStore::changes_since a random revision, a page of 100
//   window (HTTP)    GET /maps/M/tiles?x=&y=&radius_m= on an in-process
//                    `fleetmap serve` (ApiServer) over one keep-alive connection
//   change feed (HTTP) GET /maps/M/changes?since=R&limit=100
// Prints the median and p99 per query and map, and the mean tiles returned.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "api/api_server.hpp"
#include "api/tile_query.hpp"
#include "storage/open_store.hpp"
// After the project headers: httplib.h must follow Eigen (api/internal/route_context.hpp says why).
// clang-format off
#include <httplib.h>
// clang-format on

namespace fleetmap {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

struct Args {
  std::vector<std::pair<std::string, std::string>> stores;  // (uri, map)
  int queries = 2000;
  double radius_m = 60.0;
  bool http = true;
};

struct Series {
  std::string name;
  std::vector<double> ms;
  double items = 0;  // summed tiles or changes returned
};

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())))];
}

struct MapRun {
  std::string label;
  std::size_t tiles = 0;
  std::int64_t revision = 0;
  double extent_km2 = 0;
  std::vector<Series> series;
};

Result<MapRun> run_map(const std::string& uri, const std::string& map_name, const Args& a) {
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<TileStore> owned, open_store(uri));
  std::shared_ptr<TileStore> store(std::move(owned));
  FLEETMAP_ASSIGN_OR_RETURN(const MapInfo info, store->map_info(map_name));
  FLEETMAP_ASSIGN_OR_RETURN(MapFrame frame, MapFrame::create(info.origin));
  FLEETMAP_ASSIGN_OR_RETURN(TileGrid grid, TileGrid::create(info.tile_size_m));
  const api::MapContext ctx{info, frame, grid};
  // Setup, not timed: which tiles exist and where the map ends.
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<TileVersionInfo> heads, store->list_heads(info.id, std::nullopt));
  if (heads.empty()) return FailedPrecondition("map '" + map_name + "' has no tiles");
  FLEETMAP_ASSIGN_OR_RETURN(const std::int64_t revision, store->current_revision(info.id));
  TileKey lo = heads.front().key, hi = heads.front().key;
  for (const auto& h : heads) {
    lo = {std::min(lo.ix, h.key.ix), std::min(lo.iy, h.key.iy)};
    hi = {std::max(hi.ix, h.key.ix), std::max(hi.iy, h.key.iy)};
  }
  const double s = info.tile_size_m;
  const double x0 = lo.ix * s, y0 = lo.iy * s, x1 = (hi.ix + 1) * s, y1 = (hi.iy + 1) * s;

  MapRun run;
  run.label = map_name + " (" + uri + ")";
  run.tiles = heads.size();
  run.revision = revision;
  run.extent_km2 = (x1 - x0) * (y1 - y0) * 1e-6;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::uniform_int_distribution<std::size_t> pick(0, heads.size() - 1);
  std::uniform_int_distribution<std::int64_t> pick_revision(0, std::max<std::int64_t>(0, revision - 1));
  const api::TileQueryLimits limits;

  Series window{"window (store)", {}, 0}, head{"tile head (store)", {}, 0}, blob{"blob read (store)", {}, 0},
      feed{"change feed (store)", {}, 0};
  for (int i = 0; i < a.queries; ++i) {
    const double x = x0 + u(rng) * (x1 - x0), y = y0 + u(rng) * (y1 - y0);
    auto t0 = Clock::now();
    auto found = api::heads_in_disk(*store, ctx, x, y, a.radius_m, limits);
    window.ms.push_back(ms_since(t0));
    if (!found.ok()) return found.status();
    window.items += static_cast<double>(found->size());

    const TileKey key = heads[pick(rng)].key;
    t0 = Clock::now();
    auto h = store->head(info.id, key);
    head.ms.push_back(ms_since(t0));
    if (!h.ok()) return h.status();
    head.items += 1;

    t0 = Clock::now();
    auto b = store->read_head(info.id, heads[pick(rng)].key);
    blob.ms.push_back(ms_since(t0));
    if (!b.ok()) return b.status();
    blob.items += 1;

    t0 = Clock::now();
    auto c = store->changes_since(info.id, pick_revision(rng), 100);
    feed.ms.push_back(ms_since(t0));
    if (!c.ok()) return c.status();
    feed.items += static_cast<double>(c->size());
  }
  run.series = {window, head, blob, feed};

  if (a.http) {
    api::ApiServerSettings settings;
    settings.open_reads = true;
    settings.access_log = "off";
    settings.threads = 4;
    api::ApiServer server(store, settings);
    FLEETMAP_RETURN_IF_ERROR(server.bind());
    Status served;
    std::thread serving([&] { served = server.run(); });
    httplib::Client client("127.0.0.1", server.port());
    client.set_keep_alive(true);
    for (int i = 0; i < 200 && !server.is_ready(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    Series hwindow{"window (HTTP)", {}, 0}, hfeed{"change feed (HTTP)", {}, 0};
    const std::string base = "/api/v1/maps/" + map_name;
    Status failure;
    for (int i = 0; i < a.queries && failure.ok(); ++i) {
      const double x = x0 + u(rng) * (x1 - x0), y = y0 + u(rng) * (y1 - y0);
      char path[256];
      std::snprintf(path, sizeof path, "%s/tiles?x=%.3f&y=%.3f&radius_m=%.1f", base.c_str(), x, y, a.radius_m);
      auto t0 = Clock::now();
      auto res = client.Get(path);
      hwindow.ms.push_back(ms_since(t0));
      if (!res || res->status != 200) {
        failure = Unavailable(std::string("window query failed: ") + (res ? std::to_string(res->status) : "no answer"));
        break;
      }
      std::snprintf(path, sizeof path, "%s/changes?since=%lld&limit=100", base.c_str(),
                    static_cast<long long>(pick_revision(rng)));
      t0 = Clock::now();
      res = client.Get(path);
      hfeed.ms.push_back(ms_since(t0));
      if (!res || res->status != 200) {
        failure = Unavailable(std::string("change feed failed: ") + (res ? std::to_string(res->status) : "no answer"));
      }
    }
    server.stop();
    serving.join();
    FLEETMAP_RETURN_IF_ERROR(failure);
    run.series.push_back(hwindow);
    run.series.push_back(hfeed);
  }
  return run;
}

int run(const Args& a) {
  std::vector<MapRun> runs;
  for (const auto& [uri, map] : a.stores) {
    auto r = run_map(uri, map, a);
    if (!r.ok()) {
      std::fprintf(stderr, "window_bench: %s:%s: %s\n", uri.c_str(), map.c_str(), r.status().to_string().c_str());
      return 1;
    }
    runs.push_back(std::move(*r));
  }
  double load[3] = {0, 0, 0};
  if (::getloadavg(load, 3) != 3) load[0] = 0;
  std::printf("window_bench: %d queries per series, radius %.0f m, load %.1f\n", a.queries, a.radius_m, load[0]);
  for (const MapRun& r : runs) {
    std::printf("  %s: %zu tiles, revision %lld, extent %.2f km^2\n", r.label.c_str(), r.tiles,
                static_cast<long long>(r.revision), r.extent_km2);
  }
  std::printf("\n%-22s", "query");
  for (std::size_t i = 0; i < runs.size(); ++i) std::printf(" | %-30s", ("map " + std::to_string(i + 1)).c_str());
  std::printf("\n");
  for (std::size_t s = 0; s < runs.front().series.size(); ++s) {
    std::printf("%-22s", runs.front().series[s].name.c_str());
    for (const MapRun& r : runs) {
      if (s >= r.series.size()) continue;
      const Series& x = r.series[s];
      char cell[64];
      if (x.items > 0) {
        std::snprintf(cell, sizeof cell, "%.3f / %.3f ms (%.1f items)", quantile(x.ms, 0.5), quantile(x.ms, 0.99),
                      x.items / static_cast<double>(x.ms.size()));
      } else {
        std::snprintf(cell, sizeof cell, "%.3f / %.3f ms", quantile(x.ms, 0.5), quantile(x.ms, 0.99));
      }
      std::printf(" | %-30s", cell);
    }
    std::printf("\n");
  }
  // Windows on a district return fewer tiles than on a city (its extent is
  // not all mapped): the cost per tile returned is the comparable figure.
  std::printf("%-22s", "window per tile");
  for (const MapRun& r : runs) {
    const Series& w = r.series.front();
    char cell[64];
    std::snprintf(cell, sizeof cell, "%.2f us (median / mean tiles)",
                  1e3 * quantile(w.ms, 0.5) / std::max(1.0, w.items / static_cast<double>(w.ms.size())));
    std::printf(" | %-30s", cell);
  }
  std::printf("\n(median / p99; items: tiles or changes returned per query)\n");
  return 0;
}

}  // namespace
}  // namespace fleetmap

int main(int argc, char** argv) {
  fleetmap::Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "window_bench: %s needs a value\n", arg.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (arg == "--store") {
      const std::string v = value();
      const auto colon = v.rfind(':');
      if (colon == std::string::npos || colon == 0 || colon + 1 == v.size()) {
        std::fprintf(stderr, "window_bench: --store needs DB_OR_URI:MAP\n");
        return 2;
      }
      a.stores.emplace_back(v.substr(0, colon), v.substr(colon + 1));
    } else if (arg == "--queries") {
      a.queries = std::atoi(value().c_str());
    } else if (arg == "--radius") {
      a.radius_m = std::atof(value().c_str());
    } else if (arg == "--no-http") {
      a.http = false;
    } else {
      std::fprintf(stderr,
                   "usage: window_bench --store DB_OR_URI:MAP [--store ...] [--queries N] [--radius M] [--no-http]\n");
      return 2;
    }
  }
  if (a.stores.empty() || a.queries < 1 || a.queries > 1000000 || !(a.radius_m > 0 && a.radius_m <= 2000)) {
    std::fprintf(stderr, "window_bench: give --store at least once, 1 <= --queries <= 1e6, 0 < --radius <= 2000\n");
    return 2;
  }
  return fleetmap::run(a);
}
