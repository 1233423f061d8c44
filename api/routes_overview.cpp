// GET /maps/{map}/overview: every tile head in a map-frame box (or the whole
// map) with its validity and review state joined, in columns. It is what a
// map view needs to draw thousands of tiles from one small response: about
// 40 bytes a tile against ~600 for the per-tile objects of /tiles, and no
// per-tile follow-up requests for validity.
#include <algorithm>
#include <limits>
#include <optional>
#include <vector>

#include "api/http_error.hpp"
#include "api/internal/dashboard_routes.hpp"
#include "api/json_io.hpp"

namespace fleetmap::api::internal {
namespace {

using nlohmann::json;

// Far above a city district at 20 m tiles (100 km^2 = 250 000 tiles would not
// fit); a view that wide should ask for a box.
constexpr std::size_t kMaxOverviewTiles = 200000;

Result<std::optional<Box2d>> box_from_query(const httplib::Request& req) {
  const char* names[4] = {"min_x", "min_y", "max_x", "max_y"};
  int given = 0;
  for (const char* n : names) given += req.has_param(n) ? 1 : 0;
  if (given == 0) return std::optional<Box2d>();
  if (given != 4) return InvalidArgument("a box needs all of min_x, min_y, max_x, max_y");
  Box2d box;
  double* fields[4] = {&box.min_x, &box.min_y, &box.max_x, &box.max_y};
  for (int i = 0; i < 4; ++i) {
    FLEETMAP_ASSIGN_OR_RETURN(*fields[i], parse_double(req.get_param_value(names[i]), names[i]));
  }
  if (box.min_x > box.max_x || box.min_y > box.max_y) return InvalidArgument("box min must not exceed max");
  return std::optional<Box2d>(box);
}

bool key_less(const TileKey& a, const TileKey& b) { return a < b; }

void get_overview(const httplib::Request& req, httplib::Response& res, RequestContext& ctx, ServerState& state) {
  const MapContext& map = *ctx.map;
  auto box = box_from_query(req);
  if (!box.ok()) return send_error(res, box.status());
  std::optional<TileKeyRange> range;
  if (*box) {
    auto keys = map.grid.key_range(**box);
    if (!keys.ok()) return send_error(res, keys.status());
    range = *keys;
  }
  auto heads = state.store->list_heads(map.info.id, range);
  if (!heads.ok()) return send_error(res, heads.status());
  if (heads->size() > kMaxOverviewTiles) {
    return send_error(res, InvalidArgument("the overview covers " + std::to_string(heads->size()) +
                                           " tiles, more than " + std::to_string(kMaxOverviewTiles) +
                                           ": ask for a smaller box"));
  }
  // Validity and proposals are joined by key: both lists come sorted here,
  // so each head finds its row by binary search (O(n log n), no per-tile query).
  auto validity = state.store->list_validity(map.info.id, false);
  if (!validity.ok()) return send_error(res, validity.status());
  std::sort(validity->begin(), validity->end(),
            [](const TileValidity& a, const TileValidity& b) { return key_less(a.key, b.key); });
  auto proposed = state.store->list_proposed(map.info.id);
  if (!proposed.ok()) return send_error(res, proposed.status());
  std::vector<TileKey> proposed_keys;
  proposed_keys.reserve(proposed->size());
  for (const TileVersionInfo& v : *proposed) proposed_keys.push_back(v.key);
  std::sort(proposed_keys.begin(), proposed_keys.end(), key_less);
  auto revision = state.store->current_revision(map.info.id);
  if (!revision.ok()) return send_error(res, revision.status());

  const std::size_t n = heads->size();
  std::vector<std::int32_t> ix(n), iy(n);
  std::vector<std::int64_t> version(n), head_revision(n);
  std::vector<std::uint64_t> points(n);
  json score = json::array();
  std::vector<int> flagged(n, 0), has_proposal(n, 0);
  int min_ix = std::numeric_limits<int>::max(), min_iy = min_ix;
  int max_ix = std::numeric_limits<int>::min(), max_iy = max_ix;
  std::size_t flagged_count = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const TileVersionInfo& h = (*heads)[i];
    ix[i] = h.key.ix;
    iy[i] = h.key.iy;
    version[i] = h.version;
    head_revision[i] = h.revision.value_or(0);
    points[i] = h.point_count;
    min_ix = std::min(min_ix, h.key.ix);
    max_ix = std::max(max_ix, h.key.ix);
    min_iy = std::min(min_iy, h.key.iy);
    max_iy = std::max(max_iy, h.key.iy);
    const auto v = std::lower_bound(validity->begin(), validity->end(), h.key,
                                    [](const TileValidity& a, const TileKey& k) { return key_less(a.key, k); });
    if (v != validity->end() && v->key == h.key) {
      score.push_back(v->score);
      flagged[i] = v->flagged ? 1 : 0;
      flagged_count += v->flagged ? 1 : 0;
    } else {
      score.push_back(nullptr);  // never scored
    }
    has_proposal[i] = std::binary_search(proposed_keys.begin(), proposed_keys.end(), h.key, key_less) ? 1 : 0;
  }
  json extent = nullptr;
  if (n > 0) {
    const Box2d lo = map.grid.bounds({min_ix, min_iy});
    const Box2d hi = map.grid.bounds({max_ix, max_iy});
    extent = {{"min_x", lo.min_x}, {"min_y", lo.min_y}, {"max_x", hi.max_x}, {"max_y", hi.max_y}};
  }
  res.set_header("Cache-Control", "no-cache");
  const json body = {{"map", map.info.name},
             {"tile_size_m", map.info.tile_size_m},
             {"current_revision", *revision},
             {"count", n},
             {"flagged_count", flagged_count},
             {"proposed_count", proposed->size()},
             {"extent_m", extent},
             {"ix", ix},
             {"iy", iy},
             {"version", version},
             {"revision", head_revision},
             {"point_count", points},
             {"score", score},
             {"flagged", flagged},
             {"proposed", has_proposal}};
  send_json(res, 200, body);  // gzipped by the route wrapper (api/content_encoding.hpp)
}

}  // namespace

void register_overview_routes(RouteTable& routes, ServerState& state) {
  const std::string map = std::string(kApiPrefix) + "/maps/" + kMapGroup;
  routes.add("GET", map + "/overview", "getMapOverview", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               get_overview(req, res, ctx, state);
             });
}

}  // namespace fleetmap::api::internal
