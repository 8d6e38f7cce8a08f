// Command-line flags and environment variables of the server: every option of
// ServerOptions as `--name=value` (or `--name value`) and as RIGLESS_NAME (upper case,
// '-' → '_'); a flag wins over the environment, which wins over the default. Used by
// rigless-server and `rigless serve`.
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/log.h"
#include "server/server.h"

namespace rigless::server {

struct ServerCommandLine {
  ServerOptions options;
  LogLevel log_level = LogLevel::kInfo;
  bool help = false;
};

// `args` excludes the program name. `environment` is consulted through getenv.
// Errors: InvalidArgument naming the flag (unknown flag, missing or malformed value, a
// value out of range) — or the environment variable it came from.
absl::StatusOr<ServerCommandLine> ParseServerFlags(const std::vector<std::string>& args);

// The --help text: every flag, its variable, default and meaning.
std::string ServerFlagsHelp(const std::string& program);

}  // namespace rigless::server
