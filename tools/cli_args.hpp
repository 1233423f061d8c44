// Small parsers shared by the subcommands: comma lists of numbers, tile keys,
// boxes, opening a store that must exist, and the API token.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "mapserver/tile_grid.hpp"
#include "storage/status.hpp"
#include "storage/tile_key.hpp"
#include "storage/tile_store.hpp"

namespace fleetmap::tools {

// "1.5,-2,3" -> {1.5, -2, 3}; exactly between min_count and max_count values.
Result<std::vector<double>> parse_number_list(const std::string& text, std::size_t min_count, std::size_t max_count,
                                              const std::string& what);
// "12,-3" -> TileKey{12, -3}.
Result<TileKey> parse_tile_key(const std::string& text);
// "minx,miny,maxx,maxy" in metres.
Result<Box2d> parse_box(const std::string& text);

// Opens a store URI. A plain path (the SQLite default) must name an existing
// file unless `create` is set, so that a typo in a read-only command is a
// clear kNotFound instead of a new empty database.
Result<std::unique_ptr<TileStore>> open_store_uri(const std::string& uri, bool create);

// An API token: the one given on the command line, else $FLEETMAP_TOKEN
// (which keeps it out of `ps`), else empty.
std::string token_or_environment(const std::string& given);

}  // namespace fleetmap::tools
