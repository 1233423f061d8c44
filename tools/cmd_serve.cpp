// fleetmap serve: the HTTP map server (api/api_server.hpp) over a store.
// SIGINT/SIGTERM stop it gracefully: the listener closes, requests in flight
// finish, then the process exits 0.
#include <pthread.h>
#include <signal.h>

#include <chrono>
#include <iostream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "api/api_server.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"
#include "tools/config/settings_file.hpp"
#include "tools/serve_options.hpp"

namespace fleetmap::tools {
namespace {

Result<std::pair<std::string, int>> parse_listen(const std::string& text) {
  const auto colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 >= text.size()) {
    return InvalidArgument("--listen must be HOST:PORT, got '" + text + "'");
  }
  std::string host = text.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  int port = 0;
  try {
    std::size_t used = 0;
    port = std::stoi(text.substr(colon + 1), &used);
    if (used != text.size() - colon - 1) throw std::invalid_argument("trailing");
  } catch (const std::exception&) {
    return InvalidArgument("--listen port must be a number, got '" + text + "'");
  }
  if (port < 0 || port > 65535) return InvalidArgument("--listen port must be in [0, 65535]");
  return std::make_pair(host, port);
}

// The slow-client bounds, checked together before the store is opened: each
// within its range, and the pressured header deadline no longer than the
// normal one (pressure only ever shortens it).
Status check_connection_limits(const ServeOptions& o) {
  if (!(o.header_timeout_s > 0.0) || o.header_timeout_s > 600.0) {
    return InvalidArgument("--header-timeout-s must be in (0, 600]");
  }
  if (!(o.pressured_header_timeout_s > 0.0) || o.pressured_header_timeout_s > o.header_timeout_s) {
    return InvalidArgument("--pressured-header-timeout-s must be in (0, --header-timeout-s]");
  }
  if (!(o.body_timeout_s > 0.0) || o.body_timeout_s > 86400.0) {
    return InvalidArgument("--body-timeout-s must be in (0, 86400]");
  }
  if (o.reserved_workers >= o.threads) return InvalidArgument("--reserved-workers must be below --threads");
  return Status::Ok();
}

Status run_serve(const ServeOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(const auto host_port, parse_listen(o.listen));
  if (!(o.max_body_mb > 0.0) || o.max_body_mb > 4096.0) return InvalidArgument("--max-body-mb must be in (0, 4096]");
  if (!(o.blob_cache_mb >= 0.0) || o.blob_cache_mb > 65536.0) {
    return InvalidArgument("--blob-cache-mb must be in [0, 65536]");
  }
  FLEETMAP_RETURN_IF_ERROR(check_connection_limits(o));
  if (!(o.validity_sweep_s >= 0.0) || o.validity_sweep_s > 3600.0) {
    return InvalidArgument("--validity-sweep-s must be in [0, 3600]");
  }
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<TileStore> store, open_store_uri(o.db, /*create=*/false));
  std::shared_ptr<TileStore> replica;
  if (!o.read_replica.empty()) {
    // A hot standby is read-only: its schema is the primary's, replayed. A
    // primary this process just created or migrated may not have reached it
    // yet, so opening is retried for a few seconds before giving up.
    auto opened = open_store_uri(o.read_replica, /*create=*/false);
    for (int attempt = 0; !opened.ok() && attempt < 40; ++attempt) {
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
      opened = open_store_uri(o.read_replica, /*create=*/false);
    }
    if (!opened.ok()) return opened.status().with_context("--read-replica");
    replica = std::move(opened).value();
  }

  api::ApiServerSettings settings;
  settings.host = host_port.first;
  settings.port = host_port.second;
  settings.threads = o.threads;
  settings.open_reads = o.open_reads;
  settings.open_read_maps = {o.open_maps.begin(), o.open_maps.end()};
  settings.access_log = o.access_log;
  settings.assets_dir = o.assets;
  settings.max_body_bytes = static_cast<std::size_t>(o.max_body_mb * 1024.0 * 1024.0);
  settings.max_radius_m = o.max_radius_m;
  settings.max_tiles_per_query = o.max_tiles;
  settings.read_timeout_s = o.timeout_s;
  settings.write_timeout_s = o.timeout_s;
  settings.blob_cache_bytes = static_cast<std::size_t>(o.blob_cache_mb * 1024.0 * 1024.0);
  settings.cache_metadata_ttl_ms = o.cache_ttl_ms;
  settings.header_timeout_s = o.header_timeout_s;
  settings.pressured_header_timeout_s = o.pressured_header_timeout_s;
  settings.body_timeout_s = o.body_timeout_s;
  settings.keep_alive_timeout_s = o.keep_alive_timeout_s;
  settings.reserved_workers = o.reserved_workers;
  settings.max_header_bytes = o.max_header_kb << 10;
  settings.replica_max_wait_ms = o.replica_max_wait_ms;
  settings.validity_sweep_interval_s = o.validity_sweep_s;

  // Signals go to one waiting thread, never into a handler that would have to
  // be async-signal-safe: block them here, before any server thread exists.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGUSR1);  // our own "server ended, stop waiting"
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  api::ApiServer server(std::shared_ptr<TileStore>(std::move(store)), std::move(replica), settings);
  FLEETMAP_RETURN_IF_ERROR(server.bind());
  std::cerr << "fleetmap serve: listening on http://" << settings.host << ":" << server.port() << " (threads "
            << settings.threads << ", reads "
            << (settings.open_reads               ? "open"
                : settings.open_read_maps.empty() ? "need a token"
                                                  : "open for some maps")
            << (o.read_replica.empty() ? "" : ", reads from the replica") << ")" << std::endl;

  std::thread signal_waiter([&server, signals] {
    int received = 0;
    sigwait(&signals, &received);
    if (received != SIGUSR1) {
      std::cerr << "fleetmap serve: " << (received == SIGINT ? "SIGINT" : "SIGTERM") << ", finishing requests in flight"
                << std::endl;
    }
    server.stop();
  });
  const Status served = server.run();
  pthread_kill(signal_waiter.native_handle(), SIGUSR1);
  signal_waiter.join();
  std::cerr << "fleetmap serve: stopped" << std::endl;
  return served;
}

// The defaults < the settings file < the flags given: the file goes over the
// parsed options, then every flag given is applied again (CLI11 keeps what
// it parsed, and its callback writes it into the option's variable).
Status apply_settings_file_under_flags(const std::string& path, CLI::App& cmd, ServeOptions& options) {
  FLEETMAP_ASSIGN_OR_RETURN(const SettingsFile file, SettingsFile::read(path));
  FLEETMAP_RETURN_IF_ERROR(file.apply_to(options));
  for (CLI::Option* option : cmd.get_options()) {
    if (option->count() > 0) option->run_callback();
  }
  return Status::Ok();
}

}  // namespace

void add_serve_command(CLI::App& app, CommandContext& ctx) {
  auto options = std::make_shared<ServeOptions>();
  CLI::App* cmd = app.add_subcommand("serve", "Serve a map store over HTTP (JSON API under /api/v1)");
  cmd->add_option("--db", options->db, "Map store (SQLite file)")->required();
  cmd->add_option("--listen", options->listen, "HOST:PORT to listen on (port 0: any free port)")->capture_default_str();
  cmd->add_option("--threads", options->threads, "Worker threads = concurrent connections served")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  cmd->add_flag("--open-reads", options->open_reads, "Allow reads of every map without a token");
  cmd->add_option("--open-map", options->open_maps, "Allow reads of this map without a token (repeatable)");
  cmd->add_option("--access-log", options->access_log, "JSON-lines access log: '-' stdout, 'off', or a file")
      ->capture_default_str();
  cmd->add_option("--assets", options->assets,
                  "Serve the dashboard from this directory (index.html + assets/, re-read per request) instead of "
                  "the bundle built into the binary");
  cmd->add_option("--max-body-mb", options->max_body_mb, "Largest request body accepted (413 beyond)")
      ->capture_default_str();
  cmd->add_option("--max-radius-m", options->max_radius_m, "Largest radius of a tile query")->capture_default_str();
  cmd->add_option("--max-tiles", options->max_tiles, "Most tiles one query may cover")->capture_default_str();
  cmd->add_option("--blob-cache-mb", options->blob_cache_mb,
                  "Tile blobs held in memory (MiB); 0: read every blob from the store")
      ->capture_default_str();
  cmd->add_option("--cache-ttl-ms", options->cache_ttl_ms,
                  "Longest a cached tile head/validity is served (ms); 0: look it up per request")
      ->capture_default_str()
      ->check(CLI::Range(0, 5000));
  cmd->add_option("--timeout-s", options->timeout_s, "Read and write timeout per request")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600));
  cmd->add_option("--header-timeout-s", options->header_timeout_s,
                  "Longest a request's line and headers may take to arrive, in (0, 600]")
      ->capture_default_str();
  cmd->add_option("--pressured-header-timeout-s", options->pressured_header_timeout_s,
                  "The same while fewer than --reserved-workers workers are free (slow clients), at most "
                  "--header-timeout-s")
      ->capture_default_str();
  cmd->add_option("--body-timeout-s", options->body_timeout_s,
                  "Longest a request's body may take to arrive after its headers, in (0, 86400]")
      ->capture_default_str();
  cmd->add_option("--keep-alive-timeout-s", options->keep_alive_timeout_s, "Idle wait for a connection's next request")
      ->capture_default_str()
      ->check(CLI::Range(1, 600));
  cmd->add_option("--reserved-workers", options->reserved_workers,
                  "Workers kept for new connections: fewer free means under pressure (0: threads / 8)")
      ->capture_default_str();
  cmd->add_option("--max-header-kb", options->max_header_kb, "Largest request line + headers (KiB)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--read-replica", options->read_replica,
                  "A hot standby of --db (postgresql://...): reads go there unless a client's "
                  "X-Fleetmap-Min-Revision is ahead of it (docs/scale.md)");
  cmd->add_option("--replica-max-wait-ms", options->replica_max_wait_ms,
                  "How long such a read waits for the standby before going to --db")
      ->capture_default_str()
      ->check(CLI::Range(0, 10000));
  cmd->add_option("--validity-sweep-s", options->validity_sweep_s,
                  "Interval of the retry of failed validity fusions (0: only at start and after a failure)")
      ->capture_default_str();
  auto config = std::make_shared<std::string>();
  cmd->add_option("--config", *config,
                  "Settings file (TOML, docs/configuration.md; `fleetmap config dump --for serve` prints one); "
                  "flags win");
  cmd->callback([options, config, cmd, &ctx] {
    Status status = config->empty() ? Status::Ok() : apply_settings_file_under_flags(*config, *cmd, *options);
    if (status.ok()) status = run_serve(*options);
    if (!status.ok()) ctx.exit_code = report_failure("serve", status);
  });
}

}  // namespace fleetmap::tools
