// rigless-server: the pose-transfer service (see --help and docs/service.md).
#include <optional>
#include <string>

#include "cli/cli.h"
#include "core/base/version.h"
#include "server/flags.h"
#include "server/run.h"

int main(int argc, char** argv) {
  rigless::server::ServerCommandLine command_line;
  CLI::App app("", "rigless-server");
  rigless::server::AddServerFlags(app, &command_line);
  app.set_version_flag("--version", std::string("rigless-server ") + rigless::kVersion);
  if (std::optional<int> exit = rigless::cli::Parse(app, argc, argv)) return *exit;
  return rigless::server::RunServerProcess(command_line);
}
