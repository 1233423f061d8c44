// Read endpoints: maps, spatial tile queries, blobs (fleetmap format or PCD),
// history, the change feed, reports and validity.
#include <algorithm>

#include "api/http_error.hpp"
#include "api/internal/route_context.hpp"
#include "api/json_io.hpp"
#include "api/pcd_writer.hpp"
#include "api/percent_encoding.hpp"
#include "api/tile_query.hpp"
#include "storage/tile_codec.hpp"

namespace fleetmap::api::internal {
namespace {

using nlohmann::json;

constexpr const char* kImmutable = "public, max-age=31536000, immutable";

std::string head_cache_control(const ServerState& state) {
  return "public, max-age=" + std::to_string(state.settings.head_max_age_s);
}

// Version and validity beside the body, so that a client (api/tile_client)
// learns what it holds from the blob response alone, and from a 304 too.
void set_tile_headers(httplib::Response& res, const TileMetadata& meta) {
  const TileVersionInfo& info = meta.info;
  res.set_header("X-Fleetmap-Version", std::to_string(info.version));
  if (info.revision) res.set_header("X-Fleetmap-Revision", std::to_string(*info.revision));
  // Header-safe: author names come from outside the token rules.
  res.set_header("X-Fleetmap-Author", percent_encode(info.author));
  res.set_header("X-Fleetmap-Source", to_string(info.source));
  res.set_header("X-Fleetmap-State", to_string(info.state));
  res.set_header("X-Fleetmap-Created-Ms", std::to_string(info.created_unix_ms));
  res.set_header("X-Fleetmap-Point-Count", std::to_string(info.point_count));
  if (meta.validity) {
    res.set_header("X-Fleetmap-Validity-Score", std::to_string(meta.validity->score));
    res.set_header("X-Fleetmap-Flagged", meta.validity->flagged ? "1" : "0");
    res.set_header("X-Fleetmap-Validity-Updated-Ms", std::to_string(meta.validity->updated_unix_ms));
  }
}

Result<PcdFrame> pcd_frame_param(const httplib::Request& req) {
  const auto frame = query_param(req, "frame");
  if (!frame || *frame == "map") return PcdFrame::kMap;
  if (*frame == "tile") return PcdFrame::kTile;
  return InvalidArgument("parameter 'frame' must be 'map' or 'tile'");
}

// GET a blob: the head (`version` nullopt, briefly cacheable) or one version
// (immutable). Metadata and bytes come through the server's BlobCache
// (api/blob_cache.hpp): a hot tile is answered without touching the store.
void serve_blob(const httplib::Request& req, httplib::Response& res, const RequestContext& ctx, ServerState& state,
                TileKey key, std::optional<std::int64_t> version) {
  BlobCache& cache = *state.blob_cache;
  const MapId map = ctx.map->info.id;
  const auto format = query_param(req, "format");
  if (format && *format != "pcd" && *format != "fleetmap") {
    send_error(res, InvalidArgument("parameter 'format' must be 'fleetmap' or 'pcd'"));
    return;
  }
  const bool pcd = format && *format == "pcd";
  PcdFrame frame = PcdFrame::kMap;
  if (pcd) {
    auto parsed = pcd_frame_param(req);
    if (!parsed.ok()) return send_error(res, parsed.status());
    frame = *parsed;
  }
  const char* variant = pcd ? (frame == PcdFrame::kMap ? "pcd-map" : "pcd-tile") : nullptr;
  const std::string cache_control = version ? kImmutable : head_cache_control(state);

  // Only published versions are part of the map; proposed and rejected ones are
  // still readable by version (operators review them), never as a head.
  auto meta = version ? cache.version(map, key, *version) : cache.head(map, key);
  if (!meta.ok()) return send_error(res, meta.status());
  const std::shared_ptr<const TileMetadata> tile = std::move(*meta);
  const std::string etag = strong_etag(tile->info.content_hash, variant);

  // A conditional request needs only the metadata: answer 304 without the blob.
  const std::string if_none_match = req.get_header_value("If-None-Match");
  if (!if_none_match.empty() && if_none_match_hits(if_none_match, etag)) {
    res.status = 304;
    res.set_header("ETag", etag);
    res.set_header("Cache-Control", cache_control);
    set_tile_headers(res, *tile);
    state.metrics->add_not_modified();
    return;
  }
  auto blob = cache.bytes(map, tile->info);
  if (!blob.ok()) return send_error(res, blob.status());
  res.set_header("ETag", etag);
  res.set_header("Cache-Control", cache_control);
  set_tile_headers(res, *tile);
  if (!pcd) {
    std::shared_ptr<const std::string> bytes = std::move(*blob);
    state.metrics->add_tile_bytes(bytes->size());
    // Sent straight from the cached (shared, immutable) bytes: no copy per request.
    const std::size_t size = bytes->size();
    res.set_content_provider(
        size, "application/octet-stream",
        [bytes = std::move(bytes)](std::size_t offset, std::size_t length, httplib::DataSink& sink) {
          return sink.write(bytes->data() + offset, length);
        });
    return;
  }
  auto cloud = decode_tile(**blob);
  if (!cloud.ok()) return send_error(res, cloud.status().with_context("stored blob"));
  const Eigen::Vector3d origin = ctx.map->grid.origin(key);
  auto body = write_pcd_binary(*cloud, {origin.x(), origin.y(), origin.z()}, frame);
  if (!body.ok()) return send_error(res, body.status());
  state.metrics->add_tile_bytes(body->size());
  res.set_header("Content-Disposition",
                 "attachment; filename=\"tile_" + std::to_string(key.ix) + "_" + std::to_string(key.iy) + ".pcd\"");
  res.set_content(std::move(*body), "application/x-pcd");
}

json tile_entry(const std::string& map_name, const MapContext& map, const TileVersionInfo& head) {
  json j = to_json(head);
  const Box2d b = map.grid.bounds(head.key);
  j["bounds_m"] = {{"min_x", b.min_x}, {"min_y", b.min_y}, {"max_x", b.max_x}, {"max_y", b.max_y}};
  j["blob_url"] = version_blob_url(map_name, head.key, head.version);
  return j;
}

// GET /maps/{map}/tiles: by WGS84 position (lat, lon), map-frame point (x, y) or box.
void get_tiles(const httplib::Request& req, httplib::Response& res, RequestContext& ctx, ServerState& state) {
  const MapContext& map = *ctx.map;
  const TileQueryLimits limits{state.settings.max_radius_m, state.settings.max_tiles_per_query};
  auto store = read_store(state, req, ctx, res);
  if (!store.ok()) return send_error(res, store.status());
  Result<std::vector<TileVersionInfo>> heads = InvalidArgument("");
  json query;
  const bool has_box =
      req.has_param("min_x") || req.has_param("max_x") || req.has_param("min_y") || req.has_param("max_y");
  if (has_box) {
    Box2d box;
    const char* names[4] = {"min_x", "min_y", "max_x", "max_y"};
    double* fields[4] = {&box.min_x, &box.min_y, &box.max_x, &box.max_y};
    for (int i = 0; i < 4; ++i) {
      const auto text = query_param(req, names[i]);
      if (!text) return send_error(res, InvalidArgument(std::string("box query needs '") + names[i] + "'"));
      auto v = parse_double(*text, names[i]);
      if (!v.ok()) return send_error(res, v.status());
      *fields[i] = *v;
    }
    query = {{"box_m", {{"min_x", box.min_x}, {"min_y", box.min_y}, {"max_x", box.max_x}, {"max_y", box.max_y}}}};
    heads = heads_in_box(**store, map, box, limits);
  } else {
    const auto radius_text = query_param(req, "radius_m");
    if (!radius_text) return send_error(res, InvalidArgument("give 'radius_m' with lat/lon or x/y, or a box"));
    auto radius = parse_double(*radius_text, "radius_m");
    if (!radius.ok()) return send_error(res, radius.status());
    double x = 0.0, y = 0.0;
    if (req.has_param("lat") || req.has_param("lon")) {
      const auto lat_text = query_param(req, "lat");
      const auto lon_text = query_param(req, "lon");
      if (!lat_text || !lon_text) return send_error(res, InvalidArgument("a WGS84 query needs both 'lat' and 'lon'"));
      auto lat = parse_double(*lat_text, "lat");
      auto lon = parse_double(*lon_text, "lon");
      if (!lat.ok()) return send_error(res, lat.status());
      if (!lon.ok()) return send_error(res, lon.status());
      const Wgs84 p{*lat, *lon, map.info.origin.alt_m};
      if (const Status valid = validate_wgs84(p); !valid.ok()) return send_error(res, valid);
      const Eigen::Vector3d p_map = map.frame.to_map(p);
      x = p_map.x();
      y = p_map.y();
      query = {{"lat_deg", *lat}, {"lon_deg", *lon}};
    } else {
      const auto x_text = query_param(req, "x");
      const auto y_text = query_param(req, "y");
      if (!x_text || !y_text) return send_error(res, InvalidArgument("give lat/lon, x/y or a box"));
      auto px = parse_double(*x_text, "x");
      auto py = parse_double(*y_text, "y");
      if (!px.ok()) return send_error(res, px.status());
      if (!py.ok()) return send_error(res, py.status());
      x = *px;
      y = *py;
    }
    query["x_m"] = x;
    query["y_m"] = y;
    query["radius_m"] = *radius;
    heads = heads_in_disk(**store, map, x, y, *radius, limits);
  }
  if (!heads.ok()) return send_error(res, heads.status());
  json tiles = json::array();
  for (const TileVersionInfo& h : *heads) tiles.push_back(tile_entry(map.info.name, map, h));
  send_json(res, 200, {{"map", map.info.name}, {"query", query}, {"count", heads->size()}, {"tiles", tiles}});
}

Result<TileKey> key_from_path(const httplib::Request& req) { return parse_key(req.matches[2], req.matches[3]); }

}  // namespace

void register_read_routes(RouteTable& routes, ServerState& state) {
  const std::string maps = std::string(kApiPrefix) + "/maps";
  const std::string map = maps + "/" + kMapGroup;
  const std::string tile = map + "/tiles/" + kIntGroup + "/" + kIntGroup;

  routes.add("GET", maps, "listMaps", Access::kRead, false,
             [&state](const httplib::Request&, httplib::Response& res, RequestContext&) {
               auto list = state.store->list_maps();
               if (!list.ok()) return send_error(res, list.status());
               json out = json::array();
               for (const MapInfo& m : *list) out.push_back(to_json(m));
               send_json(res, 200, {{"maps", out}});
             });

  routes.add("GET", map, "getMap", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto store = read_store(state, req, ctx, res);
               if (!store.ok()) return send_error(res, store.status());
               auto revision = (*store)->current_revision(ctx.map->info.id);
               if (!revision.ok()) return send_error(res, revision.status());
               json j = to_json(ctx.map->info);
               j["current_revision"] = *revision;
               res.set_header("Cache-Control", "no-cache");
               send_json(res, 200, j);
             });

  routes.add("GET", map + "/tiles", "queryTiles", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               get_tiles(req, res, ctx, state);
             });

  routes.add("GET", tile, "getTile", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = key_from_path(req);
               if (!key.ok()) return send_error(res, key.status());
               auto store = read_store(state, req, ctx, res);
               if (!store.ok()) return send_error(res, store.status());
               auto head = (*store)->head(ctx.map->info.id, *key);
               if (!head.ok()) return send_error(res, head.status());
               auto validity = (*store)->validity(ctx.map->info.id, *key);
               if (!validity.ok() && validity.status().code() != StatusCode::kNotFound) {
                 return send_error(res, validity.status());
               }
               json j = tile_entry(ctx.map->info.name, *ctx.map, *head);
               j["validity"] = validity.ok() ? to_json(*validity) : json(nullptr);
               res.set_header("Cache-Control", "no-cache");
               send_json(res, 200, j);
             });

  routes.add("GET", tile + "/blob", "getTileBlob", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = key_from_path(req);
               if (!key.ok()) return send_error(res, key.status());
               serve_blob(req, res, ctx, state, *key, std::nullopt);
             });

  routes.add("GET", tile + "/versions/" + kVersionGroup + "/blob", "getTileVersionBlob", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = key_from_path(req);
               if (!key.ok()) return send_error(res, key.status());
               auto version = parse_int(req.matches[4], "version");
               if (!version.ok()) return send_error(res, version.status());
               serve_blob(req, res, ctx, state, *key, *version);
             });

  routes.add("GET", tile + "/versions/" + kVersionGroup, "getTileVersion", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = key_from_path(req);
               if (!key.ok()) return send_error(res, key.status());
               auto version = parse_int(req.matches[4], "version");
               if (!version.ok()) return send_error(res, version.status());
               auto store = read_store(state, req, ctx, res);
               if (!store.ok()) return send_error(res, store.status());
               auto info = (*store)->version_info(ctx.map->info.id, *key, *version);
               if (!info.ok()) return send_error(res, info.status());
               send_json(res, 200, tile_entry(ctx.map->info.name, *ctx.map, *info));
             });

  routes.add("GET", tile + "/history", "getTileHistory", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto key = key_from_path(req);
               if (!key.ok()) return send_error(res, key.status());
               auto store = read_store(state, req, ctx, res);
               if (!store.ok()) return send_error(res, store.status());
               auto history = (*store)->history(ctx.map->info.id, *key);
               if (!history.ok()) return send_error(res, history.status());
               if (history->empty()) return send_error(res, NotFound("tile has no versions"));
               json versions = json::array();
               for (const TileVersionInfo& v : *history) versions.push_back(to_json(v));
               send_json(res, 200, {{"ix", key->ix}, {"iy", key->iy}, {"versions", versions}});
             });

  routes.add("GET", map + "/changes", "getChanges", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               std::int64_t since = 0;
               if (const auto text = query_param(req, "since")) {
                 auto parsed = parse_int(*text, "since");
                 if (!parsed.ok()) return send_error(res, parsed.status());
                 if (*parsed < 0) return send_error(res, InvalidArgument("parameter 'since' must be >= 0"));
                 since = *parsed;
               }
               auto limit = page_limit(req, 500, state.settings.max_page);
               if (!limit.ok()) return send_error(res, limit.status());
               // Ask for one more than the page to know whether another page follows.
               auto store = read_store(state, req, ctx, res);
               if (!store.ok()) return send_error(res, store.status());
               auto changes = (*store)->changes_since(ctx.map->info.id, since, *limit + 1);
               if (!changes.ok()) return send_error(res, changes.status());
               auto current = (*store)->current_revision(ctx.map->info.id);
               if (!current.ok()) return send_error(res, current.status());
               const bool has_more = changes->size() > *limit;
               if (has_more) changes->resize(*limit);
               json list = json::array();
               std::int64_t next = since;
               for (const TileVersionInfo& v : *changes) {
                 list.push_back(tile_entry(ctx.map->info.name, *ctx.map, v));
                 if (v.revision) next = std::max(next, *v.revision);
               }
               send_json(res, 200,
                         {{"since", since},
                          {"current_revision", *current},
                          {"next_since", next},
                          {"has_more", has_more},
                          {"changes", list}});
             });

  routes.add(
      "GET", map + "/reports", "listReports", Access::kRead, true,
      [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
        std::int64_t after_id = 0;
        if (const auto text = query_param(req, "after_id")) {
          auto parsed = parse_int(*text, "after_id");
          if (!parsed.ok()) return send_error(res, parsed.status());
          after_id = *parsed;
        }
        std::optional<TileKey> key;
        if (req.has_param("ix") || req.has_param("iy")) {
          if (!req.has_param("ix") || !req.has_param("iy")) {
            return send_error(res, InvalidArgument("give both 'ix' and 'iy' to filter by tile"));
          }
          auto parsed = parse_key(req.get_param_value("ix"), req.get_param_value("iy"));
          if (!parsed.ok()) return send_error(res, parsed.status());
          key = *parsed;
        }
        auto limit = page_limit(req, 500, state.settings.max_page);
        if (!limit.ok()) return send_error(res, limit.status());
        auto store = read_store(state, req, ctx, res);
        if (!store.ok()) return send_error(res, store.status());
        auto reports = (*store)->list_reports(ctx.map->info.id, after_id, key, *limit);
        if (!reports.ok()) return send_error(res, reports.status());
        json list = json::array();
        std::int64_t next = after_id;
        for (const MismatchReport& r : *reports) {
          list.push_back(to_json(r));
          next = std::max(next, r.id);
        }
        send_json(res, 200, {{"reports", list}, {"next_after_id", next}, {"has_more", reports->size() == *limit}});
      });

  const auto validity_handler = [&state](bool force_flagged) {
    return [&state, force_flagged](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
      bool flagged_only = force_flagged;
      if (const auto text = query_param(req, "flagged_only")) {
        if (*text != "true" && *text != "false" && *text != "1" && *text != "0") {
          return send_error(res, InvalidArgument("parameter 'flagged_only' must be true or false"));
        }
        flagged_only = flagged_only || *text == "true" || *text == "1";
      }
      auto store = read_store(state, req, ctx, res);
      if (!store.ok()) return send_error(res, store.status());
      auto list = (*store)->list_validity(ctx.map->info.id, flagged_only);
      if (!list.ok()) return send_error(res, list.status());
      json tiles = json::array();
      for (const TileValidity& v : *list) tiles.push_back(to_json(v));
      send_json(res, 200, {{"flagged_only", flagged_only}, {"count", list->size()}, {"tiles", tiles}});
    };
  };
  routes.add("GET", map + "/validity", "listValidity", Access::kRead, true, validity_handler(false));
  routes.add("GET", map + "/flagged", "listFlagged", Access::kRead, true, validity_handler(true));

  routes.add("GET", map + "/proposed", "listProposed", Access::kRead, true,
             [&state](const httplib::Request& req, httplib::Response& res, RequestContext& ctx) {
               auto store = read_store(state, req, ctx, res);
               if (!store.ok()) return send_error(res, store.status());
               auto list = (*store)->list_proposed(ctx.map->info.id);
               if (!list.ok()) return send_error(res, list.status());
               json out = json::array();
               for (const TileVersionInfo& v : *list) out.push_back(tile_entry(ctx.map->info.name, *ctx.map, v));
               send_json(res, 200, {{"versions", out}});
             });
}

}  // namespace fleetmap::api::internal
