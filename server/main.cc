// rigless-server: the pose-transfer service (see --help and docs/service.md).
#include <csignal>
#include <cstdio>
#include <string>
#include <vector>

#include "server/flags.h"
#include "server/log.h"
#include "server/server.h"

int main(int argc, char** argv) {
  using namespace rigless::server;
  // Block the stop signals in every thread (gRPC's included) before any is created, so
  // that sigwait below receives them and shuts down in an orderly way.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  absl::StatusOr<ServerCommandLine> command_line =
      ParseServerFlags(std::vector<std::string>(argv + 1, argv + argc));
  if (!command_line.ok()) {
    std::fprintf(stderr, "rigless-server: %s\n",
                 std::string(command_line.status().message()).c_str());
    return 2;
  }
  if (command_line->help) {
    std::fputs(ServerFlagsHelp("rigless-server").c_str(), stdout);
    return 0;
  }
  SetLogLevel(command_line->log_level);
  absl::StatusOr<std::unique_ptr<RiglessServer>> server =
      RiglessServer::Start(command_line->options);
  if (!server.ok()) {
    Log(LogLevel::kError, "start_failed", {{"error", std::string(server.status().message())}});
    return 1;
  }
  int signal = 0;
  sigwait(&stop_signals, &signal);
  Log(LogLevel::kInfo, "signal", {{"signal", signal == SIGTERM ? "SIGTERM" : "SIGINT"}});
  (*server)->Shutdown();
  return 0;
}
