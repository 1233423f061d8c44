// fleetmap token add|list|revoke: API tokens for `fleetmap serve`. Only the
// SHA-256 of a secret is stored; `add` prints the secret once.
#include <iostream>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "api/auth.hpp"
#include "api/json_io.hpp"
#include "tools/cli_args.hpp"
#include "tools/commands.hpp"

namespace fleetmap::tools {
namespace {

struct TokenOptions {
  std::string db;
  std::string name;
  std::string role = "reader";
  bool json = false;
};

Status run_add(const TokenOptions& o) {
  FLEETMAP_RETURN_IF_ERROR(api::validate_token_name(o.name));
  const auto role = parse_role(o.role);
  if (!role) return InvalidArgument("--role must be reader, robot, operator or admin, got '" + o.role + "'");
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<TileStore> store, open_store_uri(o.db, /*create=*/false));
  FLEETMAP_ASSIGN_OR_RETURN(const std::string secret, api::generate_token_secret());
  ApiToken token;
  token.name = o.name;
  token.role = *role;
  token.secret_sha256_hex = api::hash_token_secret(secret);
  FLEETMAP_ASSIGN_OR_RETURN(const ApiToken stored, store->add_token(token));
  if (o.json) {
    nlohmann::json j = api::to_json(stored);
    j["secret"] = secret;
    std::cout << j.dump() << "\n";
  } else {
    std::cerr << "token '" << stored.name << "' (" << to_string(stored.role)
              << ") created; its secret is shown only now:\n";
    std::cout << secret << "\n";
  }
  return Status::Ok();
}

Status run_list(const TokenOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<TileStore> store, open_store_uri(o.db, /*create=*/false));
  FLEETMAP_ASSIGN_OR_RETURN(const std::vector<ApiToken> tokens, store->list_tokens());
  if (o.json) {
    nlohmann::json list = nlohmann::json::array();
    for (const ApiToken& t : tokens) list.push_back(api::to_json(t));
    std::cout << list.dump(2) << "\n";
    return Status::Ok();
  }
  std::cout << "name\trole\tcreated_unix_ms\tstate\n";
  for (const ApiToken& t : tokens) {
    std::cout << t.name << '\t' << to_string(t.role) << '\t' << t.created_unix_ms << '\t'
              << (t.revoked_unix_ms ? "revoked" : "active") << '\n';
  }
  return Status::Ok();
}

Status run_revoke(const TokenOptions& o) {
  FLEETMAP_ASSIGN_OR_RETURN(std::unique_ptr<TileStore> store, open_store_uri(o.db, /*create=*/false));
  FLEETMAP_RETURN_IF_ERROR(store->revoke_token(o.name));
  std::cerr << "token '" << o.name << "' revoked (a running server forgets it within seconds)\n";
  return Status::Ok();
}

}  // namespace

void add_token_command(CLI::App& app, CommandContext& ctx) {
  auto options = std::make_shared<TokenOptions>();
  CLI::App* cmd = app.add_subcommand("token", "Manage API tokens (stored hashed in the map store)");
  cmd->require_subcommand(1);

  CLI::App* add = cmd->add_subcommand("add", "Create a token and print its secret once");
  add->add_option("name", options->name, "Token name, recorded as the author of its writes")->required();
  add->add_option("--role", options->role, "reader | robot | operator | admin")->capture_default_str();
  add->add_option("--db", options->db, "Map store")->required();
  add->add_flag("--json", options->json, "Print JSON (includes the secret)");
  add->callback([options, &ctx] {
    const Status s = run_add(*options);
    if (!s.ok()) ctx.exit_code = report_failure("token add", s);
  });

  CLI::App* list = cmd->add_subcommand("list", "List tokens (never their secrets)");
  list->add_option("--db", options->db, "Map store")->required();
  list->add_flag("--json", options->json, "Print JSON");
  list->callback([options, &ctx] {
    const Status s = run_list(*options);
    if (!s.ok()) ctx.exit_code = report_failure("token list", s);
  });

  CLI::App* revoke = cmd->add_subcommand("revoke", "Revoke a token by name");
  revoke->add_option("name", options->name, "Token name")->required();
  revoke->add_option("--db", options->db, "Map store")->required();
  revoke->callback([options, &ctx] {
    const Status s = run_revoke(*options);
    if (!s.ok()) ctx.exit_code = report_failure("token revoke", s);
  });
}

}  // namespace fleetmap::tools
