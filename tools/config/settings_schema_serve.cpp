// [serve]: `fleetmap serve`'s options (tools/serve_options.hpp).
#include "tools/config/settings_schema.hpp"
#include "tools/config/settings_schema_tables.hpp"

namespace fleetmap::tools {

void visit_serve_options(SettingsVisitor& v, ServeOptions& s) {
  v.table("serve", "fleetmap serve (api/api_server.hpp); command-line flags win", [&] {
    v.text("listen", s.listen, {}, "HOST:PORT to listen on (port 0: any free port)");
    v.count("threads", s.threads, 1, 1024, "worker threads = concurrent connections served");
    v.flag("open_reads", s.open_reads, "allow reads of every map without a token");
    v.text_list("open_maps", s.open_maps, 1024, "maps readable without a token");
    v.text("access_log", s.access_log, {}, "JSON-lines access log: '-' stdout, 'off', or a file");
    v.text("assets", s.assets, {}, "serve the dashboard from this directory (empty: the bundle built in)");
    v.number("max_body_mb", s.max_body_mb, positive(4096.0), "MiB, largest request body accepted (413 beyond)");
    v.number("max_radius_m", s.max_radius_m, positive(), "m, largest radius of a tile query");
    v.count("max_tiles", s.max_tiles, 1, 10'000'000, "most tiles one query may cover");
    v.count("timeout_s", s.timeout_s, 1, 3600, "s, read and write timeout per request");
    v.number("header_timeout_s", s.header_timeout_s, positive(600.0),
             "s, request line and headers must arrive within this");
    v.number("pressured_header_timeout_s", s.pressured_header_timeout_s, positive(600.0),
             "s, ...when the workers are nearly all busy");
    v.number("body_timeout_s", s.body_timeout_s, positive(86400.0), "s, the body must arrive within this");
    v.count("keep_alive_timeout_s", s.keep_alive_timeout_s, 1, 600, "s, idle wait for a connection's next request");
    v.count("reserved_workers", s.reserved_workers, 0, 1023, "workers kept for new connections (0: threads / 8)");
    v.count("max_header_kb", s.max_header_kb, 1, 1024, "KiB, largest request line + headers");
    v.number("blob_cache_mb", s.blob_cache_mb, non_negative(65536.0), "MiB, tile blob cache (0: off)");
    v.count("cache_ttl_ms", s.cache_ttl_ms, 0, 5000,
            "ms, longest a cached tile head/validity is served (0: per request)");
    v.text("read_replica", s.read_replica, {}, "a hot standby of the store for reads (empty: none; docs/scale.md)");
    v.count("replica_max_wait_ms", s.replica_max_wait_ms, 0, 10000,
            "ms, a read ahead of the standby waits this long before going to the primary");
    v.number("validity_sweep_s", s.validity_sweep_s, non_negative(3600.0),
             "s, interval of the retry of failed validity fusions (0: at start and after a failure only)");
  });
}

}  // namespace fleetmap::tools
