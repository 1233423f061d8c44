#include "api/openapi.hpp"

namespace fleetmap::api {
namespace {

// Kept as JSON text so that it reads like the document it is; a test parses it.
constexpr const char* kDocument = R"json({
  "openapi": "3.0.3",
  "info": {
    "title": "fleetmap map server",
    "version": "1.0.0",
    "description": "A fleet-shared, versioned point-cloud map. Tiles are squares of a map's metric frame (ENU at the map origin); blobs are fleetmap's tile encoding (storage/tile_codec.hpp) or binary PCD. Errors are {\"error\": {\"code\", \"message\"}}. Blob ETags are the SHA-256 of the blob; versioned URLs are immutable."
  },
  "servers": [{"url": "/api/v1"}],
  "components": {
    "securitySchemes": {"bearer": {"type": "http", "scheme": "bearer", "description": "Roles reader < robot < operator < admin. Reads may be open (fleetmap serve --open-reads / --open-map)."}},
    "parameters": {
      "map": {"name": "map", "in": "path", "required": true, "schema": {"type": "string", "pattern": "^[A-Za-z0-9._-]{1,128}$"}},
      "ix": {"name": "ix", "in": "path", "required": true, "schema": {"type": "integer"}},
      "iy": {"name": "iy", "in": "path", "required": true, "schema": {"type": "integer"}},
      "version": {"name": "version", "in": "path", "required": true, "schema": {"type": "integer", "minimum": 1}},
      "limit": {"name": "limit", "in": "query", "schema": {"type": "integer", "minimum": 1, "maximum": 1000}},
      "format": {"name": "format", "in": "query", "schema": {"type": "string", "enum": ["fleetmap", "pcd"]}, "description": "pcd: binary PCD 0.7, fields x y z intensity (float32)."},
      "frame": {"name": "frame", "in": "query", "schema": {"type": "string", "enum": ["map", "tile"]}, "description": "PCD only. map (default): metres in the map frame (float32, ~1 mm within 8 km of the origin). tile: relative to the tile origin, VIEWPOINT = tile origin."},
      "ifNoneMatch": {"name": "If-None-Match", "in": "header", "schema": {"type": "string"}}
    },
    "schemas": {
      "Error": {"type": "object", "required": ["error"], "properties": {"error": {"type": "object", "required": ["code", "message"], "properties": {"code": {"type": "string", "example": "NOT_FOUND"}, "message": {"type": "string"}}}}},
      "Conflict": {"type": "object", "properties": {"error": {"$ref": "#/components/schemas/Error/properties/error"}, "current_head": {"nullable": true, "allOf": [{"$ref": "#/components/schemas/TileVersion"}]}}},
      "Map": {"type": "object", "properties": {"id": {"type": "integer"}, "name": {"type": "string"}, "frame": {"type": "string"}, "origin": {"type": "object", "properties": {"lat_deg": {"type": "number"}, "lon_deg": {"type": "number"}, "alt_m": {"type": "number"}}}, "tile_size_m": {"type": "number"}, "quantization_m": {"type": "number"}, "created_unix_ms": {"type": "integer"}, "description": {"type": "string"}, "current_revision": {"type": "integer"}}},
      "TileVersion": {"type": "object", "properties": {"ix": {"type": "integer"}, "iy": {"type": "integer"}, "version": {"type": "integer"}, "parent_version": {"type": "integer", "nullable": true}, "author": {"type": "string"}, "source": {"type": "string", "enum": ["survey", "repair", "manual"]}, "state": {"type": "string", "enum": ["proposed", "published", "rejected"]}, "created_unix_ms": {"type": "integer"}, "message": {"type": "string"}, "point_count": {"type": "integer"}, "content_hash": {"type": "string", "description": "lowercase hex SHA-256 of the blob; the ETag"}, "blob_bytes": {"type": "integer"}, "revision": {"type": "integer", "nullable": true}, "rollback_of": {"type": "integer", "nullable": true}, "evidence_json": {"type": "string"}, "blob_url": {"type": "string"}, "bounds_m": {"type": "object"}}},
      "Validity": {"type": "object", "properties": {"ix": {"type": "integer"}, "iy": {"type": "integer"}, "score": {"type": "number", "minimum": 0, "maximum": 1}, "flagged": {"type": "boolean"}, "evidence_json": {"type": "string"}, "updated_unix_ms": {"type": "integer"}}},
      "Report": {"type": "object", "required": ["report_uid", "ix", "iy"], "properties": {"report_uid": {"type": "string", "maxLength": 128, "description": "chosen by the sender; a retried uid is stored once"}, "ix": {"type": "integer"}, "iy": {"type": "integer"}, "robot_id": {"type": "string"}, "observed_unix_ms": {"type": "integer"}, "tile_version": {"type": "integer"}, "points_in_tile": {"type": "integer"}, "inlier_ratio": {"type": "number"}, "unexplained_ratio": {"type": "number"}, "free_space_violation_ratio": {"type": "number"}, "pose_disagreement_m": {"type": "number"}, "pose_std_m": {"type": "number"}, "detail_json": {"type": "string"}}}
    },
    "responses": {
      "Error": {"description": "error", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Error"}}}},
      "Conflict": {"description": "the tile moved on; current_head is its head now", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Conflict"}}}},
      "Blob": {"description": "tile blob; ETag, Cache-Control and X-Fleetmap-Version/-Revision/-Author/-Source/-State/-Created-Ms/-Point-Count, X-Fleetmap-Validity-Score/-Flagged headers", "content": {"application/octet-stream": {}, "application/x-pcd": {}}},
      "NotModified": {"description": "If-None-Match matched the current ETag"}
    }
  },
  "security": [{"bearer": []}],
  "paths": {
    "/maps": {"get": {"operationId": "listMaps", "summary": "Maps in the store", "responses": {"200": {"description": "maps"}, "401": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}": {"get": {"operationId": "getMap", "summary": "Map metadata and current revision", "parameters": [{"$ref": "#/components/parameters/map"}], "responses": {"200": {"description": "map", "content": {"application/json": {"schema": {"$ref": "#/components/schemas/Map"}}}}, "404": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/tiles": {"get": {"operationId": "queryTiles", "summary": "Tile heads within radius_m of a WGS84 position (lat, lon) or map-frame point (x, y), or in a map-frame box (min_x, min_y, max_x, max_y); answered from the key index", "parameters": [{"$ref": "#/components/parameters/map"}, {"name": "lat", "in": "query", "schema": {"type": "number"}}, {"name": "lon", "in": "query", "schema": {"type": "number"}}, {"name": "x", "in": "query", "schema": {"type": "number"}}, {"name": "y", "in": "query", "schema": {"type": "number"}}, {"name": "radius_m", "in": "query", "schema": {"type": "number", "minimum": 0}}, {"name": "min_x", "in": "query", "schema": {"type": "number"}}, {"name": "min_y", "in": "query", "schema": {"type": "number"}}, {"name": "max_x", "in": "query", "schema": {"type": "number"}}, {"name": "max_y", "in": "query", "schema": {"type": "number"}}], "responses": {"200": {"description": "tiles"}, "400": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/tiles/{ix}/{iy}": {"get": {"operationId": "getTile", "summary": "A tile's head and validity", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}], "responses": {"200": {"description": "head"}, "404": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/tiles/{ix}/{iy}/blob": {"get": {"operationId": "getTileBlob", "summary": "The head's blob (Cache-Control max-age=5, revalidate with If-None-Match)", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}, {"$ref": "#/components/parameters/format"}, {"$ref": "#/components/parameters/frame"}, {"$ref": "#/components/parameters/ifNoneMatch"}], "responses": {"200": {"$ref": "#/components/responses/Blob"}, "304": {"$ref": "#/components/responses/NotModified"}, "404": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/tiles/{ix}/{iy}/versions": {"post": {"operationId": "commitTileVersion", "summary": "Commit a new version (operator). Body: encoded tile. 409 with current_head when based_on_version is not the head.", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}, {"name": "based_on_version", "in": "query", "required": true, "schema": {"type": "string"}, "description": "the head's version, or 'none' for a new tile"}, {"name": "state", "in": "query", "schema": {"type": "string", "enum": ["published", "proposed"]}}, {"name": "source", "in": "query", "schema": {"type": "string", "enum": ["survey", "repair", "manual"]}}, {"name": "message", "in": "query", "schema": {"type": "string"}}, {"name": "evidence_json", "in": "query", "schema": {"type": "string"}}], "requestBody": {"required": true, "content": {"application/octet-stream": {}}}, "responses": {"201": {"description": "the new version"}, "400": {"$ref": "#/components/responses/Error"}, "401": {"$ref": "#/components/responses/Error"}, "403": {"$ref": "#/components/responses/Error"}, "409": {"$ref": "#/components/responses/Conflict"}, "413": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/tiles/{ix}/{iy}/versions/{version}": {"get": {"operationId": "getTileVersion", "summary": "One version's metadata", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}, {"$ref": "#/components/parameters/version"}], "responses": {"200": {"description": "version"}, "404": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/tiles/{ix}/{iy}/versions/{version}/blob": {"get": {"operationId": "getTileVersionBlob", "summary": "One version's blob (immutable)", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}, {"$ref": "#/components/parameters/version"}, {"$ref": "#/components/parameters/format"}, {"$ref": "#/components/parameters/frame"}, {"$ref": "#/components/parameters/ifNoneMatch"}], "responses": {"200": {"$ref": "#/components/responses/Blob"}, "304": {"$ref": "#/components/responses/NotModified"}, "404": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/tiles/{ix}/{iy}/versions/{version}/publish": {"post": {"operationId": "publishTileVersion", "summary": "Publish a proposed version (operator); 409 if the head moved past its parent", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}, {"$ref": "#/components/parameters/version"}], "responses": {"200": {"description": "published"}, "409": {"$ref": "#/components/responses/Conflict"}}}},
    "/maps/{map}/tiles/{ix}/{iy}/versions/{version}/reject": {"post": {"operationId": "rejectTileVersion", "summary": "Reject a proposed version (operator). Body {\"reason\": ...}", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}, {"$ref": "#/components/parameters/version"}], "responses": {"200": {"description": "rejected"}, "409": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/tiles/{ix}/{iy}/rollback": {"post": {"operationId": "rollbackTile", "summary": "New head with an older version's content (operator). Body {\"to_version\", \"based_on_version\", \"message\"}", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}], "responses": {"201": {"description": "the new version"}, "409": {"$ref": "#/components/responses/Conflict"}}}},
    "/maps/{map}/tiles/{ix}/{iy}/history": {"get": {"operationId": "getTileHistory", "summary": "Every version of a tile, oldest first", "parameters": [{"$ref": "#/components/parameters/map"}, {"$ref": "#/components/parameters/ix"}, {"$ref": "#/components/parameters/iy"}], "responses": {"200": {"description": "versions"}, "404": {"$ref": "#/components/responses/Error"}}}},
    "/maps/{map}/changes": {"get": {"operationId": "getChanges", "summary": "Versions published after revision `since`, ascending; page with next_since while has_more", "parameters": [{"$ref": "#/components/parameters/map"}, {"name": "since", "in": "query", "schema": {"type": "integer", "minimum": 0}}, {"$ref": "#/components/parameters/limit"}], "responses": {"200": {"description": "changes"}}}},
    "/maps/{map}/reports": {
      "get": {"operationId": "listReports", "summary": "Mismatch reports with id > after_id, optionally of one tile (ix, iy)", "parameters": [{"$ref": "#/components/parameters/map"}, {"name": "after_id", "in": "query", "schema": {"type": "integer"}}, {"name": "ix", "in": "query", "schema": {"type": "integer"}}, {"name": "iy", "in": "query", "schema": {"type": "integer"}}, {"$ref": "#/components/parameters/limit"}], "responses": {"200": {"description": "reports"}}},
      "post": {"operationId": "postReports", "summary": "Upload mismatch reports (robot): one object, an array or {\"reports\": [...]}, at most 1000; idempotent by report_uid", "parameters": [{"$ref": "#/components/parameters/map"}], "requestBody": {"required": true, "content": {"application/json": {"schema": {"type": "object", "properties": {"reports": {"type": "array", "items": {"$ref": "#/components/schemas/Report"}}}}}}}, "responses": {"200": {"description": "per-report result {report_uid, id, duplicate}"}, "400": {"$ref": "#/components/responses/Error"}, "413": {"$ref": "#/components/responses/Error"}}}
    },
    "/maps/{map}/validity": {"get": {"operationId": "listValidity", "summary": "Validity scores (flagged_only=true for flagged tiles)", "parameters": [{"$ref": "#/components/parameters/map"}, {"name": "flagged_only", "in": "query", "schema": {"type": "boolean"}}], "responses": {"200": {"description": "scores", "content": {"application/json": {"schema": {"type": "object", "properties": {"tiles": {"type": "array", "items": {"$ref": "#/components/schemas/Validity"}}}}}}}}}},
    "/maps/{map}/flagged": {"get": {"operationId": "listFlagged", "summary": "Tiles flagged for repair", "parameters": [{"$ref": "#/components/parameters/map"}], "responses": {"200": {"description": "flagged tiles"}}}},
    "/maps/{map}/proposed": {"get": {"operationId": "listProposed", "summary": "Versions awaiting review", "parameters": [{"$ref": "#/components/parameters/map"}], "responses": {"200": {"description": "proposed versions"}}}},
    "/auth/whoami": {"get": {"operationId": "whoami", "summary": "The caller's token name and role", "responses": {"200": {"description": "token"}, "401": {"$ref": "#/components/responses/Error"}}}},
    "/openapi.json": {"get": {"operationId": "getOpenApi", "security": [], "summary": "This document", "responses": {"200": {"description": "OpenAPI 3"}}}},
    "/healthz": {"servers": [{"url": "/"}], "get": {"operationId": "healthz", "security": [], "summary": "Liveness (at /healthz)", "responses": {"200": {"description": "alive"}}}},
    "/readyz": {"servers": [{"url": "/"}], "get": {"operationId": "readyz", "security": [], "summary": "Readiness (at /readyz): store reachable and not draining", "responses": {"200": {"description": "ready"}, "503": {"$ref": "#/components/responses/Error"}}}},
    "/metrics": {"servers": [{"url": "/"}], "get": {"operationId": "metrics", "security": [], "summary": "Prometheus text format (at /metrics)", "responses": {"200": {"description": "metrics"}}}}
  }
})json";

}  // namespace

const std::string& openapi_document() {
  static const std::string document(kDocument);
  return document;
}

}  // namespace fleetmap::api
