// Command-line flags and environment variables of the server: every option of
// ServerOptions as `--name=value` (or `--name value`) and as RIGLESS_NAME (upper case,
// '-' → '_'); a flag wins over the environment, which wins over the default. Defaults are
// read from ServerOptions itself, so --help cannot drift from the code. Used by
// rigless-server and `rigless serve`.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "cli/cli.h"
#include "server/log.h"
#include "server/server.h"

namespace rigless::server {

struct ServerCommandLine {
  ServerOptions options;
  LogLevel log_level = LogLevel::kInfo;
};

// Declares every server flag on `app` (and the description of the server); parsing `app`
// fills `*out`, which must outlive it. The defaults shown are `*out`'s values now.
void AddServerFlags(CLI::App& app, ServerCommandLine* out);

// The flags alone, parsed from `args` (no program name). Errors: InvalidArgument with
// CLI11's message naming the flag (unknown flag, missing or malformed value, a value out of
// range, an unreadable token file). --help is an error too here (a program prints it).
absl::StatusOr<ServerCommandLine> ParseServerFlags(const std::vector<std::string>& args);

// The --help text: every flag, its variable, default and meaning.
std::string ServerFlagsHelp(const std::string& program);

}  // namespace rigless::server
