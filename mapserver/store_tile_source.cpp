#include "mapserver/store_tile_source.hpp"

#include "storage/tile_codec.hpp"

namespace fleetmap {

Result<std::unique_ptr<StoreTileSource>> StoreTileSource::open(std::shared_ptr<TileStore> store,
                                                               const std::string& map_name) {
  if (!store) return InvalidArgument("StoreTileSource needs a store");
  FLEETMAP_ASSIGN_OR_RETURN(MapInfo map, store->map_info(map_name));
  return std::unique_ptr<StoreTileSource>(new StoreTileSource(std::move(store), std::move(map)));
}

Result<std::shared_ptr<const LoadedTile>> StoreTileSource::fetch(TileKey key) {
  FLEETMAP_ASSIGN_OR_RETURN(TileBlob blob, store_->read_head(map_.id, key));
  auto tile = std::make_shared<LoadedTile>();
  auto cloud = decode_tile(blob.bytes);
  if (!cloud.ok()) {
    return cloud.status().with_context("tile " + std::to_string(key.ix) + "," + std::to_string(key.iy) + " v" +
                                       std::to_string(blob.info.version));
  }
  if (cloud->key != key) {
    return DataLoss("stored blob of tile " + std::to_string(key.ix) + "," + std::to_string(key.iy) +
                    " carries another key");
  }
  tile->info = std::move(blob.info);
  tile->cloud = std::move(cloud).value();
  auto validity = store_->validity(map_.id, key);
  if (validity.ok()) {
    tile->validity = std::move(validity).value();
  } else if (validity.status().code() != StatusCode::kNotFound) {
    return validity.status();
  }
  return std::shared_ptr<const LoadedTile>(std::move(tile));
}

Result<std::vector<TileKey>> StoreTileSource::keys_in(const TileKeyRange& range) {
  FLEETMAP_ASSIGN_OR_RETURN(std::vector<TileVersionInfo> heads, store_->list_heads(map_.id, range));
  std::vector<TileKey> keys;
  keys.reserve(heads.size());
  for (const TileVersionInfo& h : heads) keys.push_back(h.key);
  return keys;
}

}  // namespace fleetmap
