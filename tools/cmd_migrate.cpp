// fleetmap migrate --from SRC --to DST: copies a whole tile store between
// backends (SQLite <-> PostgreSQL) with every version, validity row, report
// and token, resumable after a kill, verified by digests at the end
// (storage/store_migration.hpp).
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "storage/open_store.hpp"
#include "storage/sha256.hpp"
#include "storage/store_migration.hpp"
#include "tools/commands.hpp"

namespace fleetmap::tools {
namespace {

struct MigrateOptions {
  std::string from;
  std::string to;
  std::string job;
  std::size_t batch_rows = 256;
  std::size_t batch_mib = 32;
  std::size_t stop_after_batches = 0;
  bool skip_blob_check = false;
  bool json = false;
};

nlohmann::json digest_json(const StoreDigest& d) {
  nlohmann::json maps = nlohmann::json::array();
  for (const MapDigest& m : d.maps) {
    maps.push_back({{"name", m.name},
                    {"revision", m.revision},
                    {"versions", m.versions},
                    {"heads", m.heads},
                    {"validity", m.validity},
                    {"reports", m.reports},
                    {"blob_bytes", m.blob_bytes},
                    {"sha256", m.sha256}});
  }
  return {{"maps", maps}, {"tokens", d.tokens}, {"sha256", d.sha256}};
}

// A source must exist: opening a mistyped SQLite path would create it empty.
Status check_source_exists(const std::string& uri) {
  FLEETMAP_ASSIGN_OR_RETURN(const StoreLocation location, parse_store_uri(uri));
  if (!location.postgresql && !std::filesystem::exists(location.target)) {
    return NotFound("source store '" + location.target + "' does not exist");
  }
  return Status::Ok();
}

Status run_migrate(const MigrateOptions& o) {
  if (o.from == o.to) return InvalidArgument("--from and --to name the same store");
  if (o.batch_rows < 1 || o.batch_rows > 100000) return InvalidArgument("--batch-rows must be within [1, 100000]");
  if (o.batch_mib < 1 || o.batch_mib > 4096) return InvalidArgument("--batch-mib must be within [1, 4096]");
  FLEETMAP_RETURN_IF_ERROR(check_source_exists(o.from));
  auto from = open_store_transfer(o.from);
  if (!from.ok()) return from.status().with_context("source");
  auto to = open_store_transfer(o.to);
  if (!to.ok()) return to.status().with_context("destination");

  MigrationOptions options;
  // The job names the source, never its URI (which may hold a password).
  options.job = o.job.empty() ? "from-" + sha256_hex(o.from).substr(0, 16) : o.job;
  options.batch_rows = o.batch_rows;
  options.batch_bytes = o.batch_mib << 20;
  options.stop_after_batches = o.stop_after_batches;
  options.verify_blobs = !o.skip_blob_check;
  if (!o.json) options.log = [](const std::string& line) { std::cerr << "fleetmap migrate: " << line << "\n"; };
  FLEETMAP_ASSIGN_OR_RETURN(const MigrationReport report, migrate_store(**from, **to, options));

  if (o.json) {
    std::cout << nlohmann::json{{"from", (*from)->backend()},
                                {"to", (*to)->backend()},
                                {"job", options.job},
                                {"batches", report.batches},
                                {"resumed_stages", report.resumed_stages},
                                {"sent",
                                 {{"tokens", report.tokens},
                                  {"versions", report.versions},
                                  {"validity", report.validity},
                                  {"reports", report.reports},
                                  {"blob_bytes", report.blob_bytes}}},
                                {"source", digest_json(report.source)},
                                {"destination", digest_json(report.destination)},
                                {"verified", true}}
                     .dump(2)
              << "\n";
    return Status::Ok();
  }
  std::cout << "migrated " << (*from)->backend() << " -> " << (*to)->backend() << " in " << report.batches << " batches"
            << (report.resumed_stages > 0 ? " (resumed)" : "") << "\n";
  std::cout << "map\trevision\tversions\theads\tvalidity\treports\tsha256\n";
  for (const MapDigest& m : report.destination.maps) {
    std::cout << m.name << '\t' << m.revision << '\t' << m.versions << '\t' << m.heads << '\t' << m.validity << '\t'
              << m.reports << '\t' << m.sha256 << '\n';
  }
  std::cout << "tokens\t" << report.destination.tokens << "\n";
  std::cout << "verified: source and destination digests are equal (" << report.destination.sha256 << ")\n";
  return Status::Ok();
}

}  // namespace

void add_migrate_command(CLI::App& app, CommandContext& ctx) {
  auto o = std::make_shared<MigrateOptions>();
  CLI::App* cmd = app.add_subcommand(
      "migrate", "Copy a whole store to another backend (SQLite <-> PostgreSQL), resumable and verified");
  cmd->add_option("--from", o->from, "Source store (path, sqlite:PATH or postgresql://...); left unchanged")
      ->required();
  cmd->add_option("--to", o->to, "Destination store; created if missing, must be empty or a partial copy of --from")
      ->required();
  cmd->add_option("--job", o->job, "Name of the copy's progress marker (default: derived from --from)");
  cmd->add_option("--batch-rows", o->batch_rows, "Rows per destination transaction")->capture_default_str();
  cmd->add_option("--batch-mib", o->batch_mib, "Blob MiB per destination transaction (bounds memory)")
      ->capture_default_str();
  cmd->add_option("--stop-after-batches", o->stop_after_batches,
                  "Stop after N batches, as a kill would (for testing resumption)");
  cmd->add_flag("--skip-blob-check", o->skip_blob_check,
                "Verify by row digests only; do not re-read and hash every destination blob");
  cmd->add_flag("--json", o->json, "Print the report as JSON");
  cmd->callback([o, &ctx] {
    const Status s = run_migrate(*o);
    if (!s.ok()) ctx.exit_code = report_failure("migrate", s);
  });
}

}  // namespace fleetmap::tools
