#include "server/run.h"

#include <atomic>
#include <csignal>
#include <ctime>
#include <thread>

#include "server/log.h"
#include "server/server.h"

namespace rigless::server {

int RunServerProcess(const ServerCommandLine& command_line) {
  // Block the stop signals in every thread (gRPC's included) before any is created, so
  // that sigwait below receives them and the server drains in order.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  SetLogLevel(command_line.log_level);
  absl::StatusOr<std::unique_ptr<RiglessServer>> server =
      RiglessServer::Start(command_line.options);
  if (!server.ok()) {
    Log(LogLevel::kError, "start_failed", {{"error", std::string(server.status().message())}});
    return 1;
  }
  int signal = 0;
  sigwait(&stop_signals, &signal);
  Log(LogLevel::kInfo, "signal", {{"signal", signal == SIGTERM ? "SIGTERM" : "SIGINT"}});
  // The drain runs on its own thread so that a second signal (an operator's second ^C)
  // can cut its delay short: new calls are refused from then on.
  std::atomic<bool> drained{false};
  std::thread drain([&] {
    (*server)->Shutdown();
    drained.store(true);
  });
  const timespec poll = {0, 100'000'000};
  while (!drained.load()) {
    if (sigtimedwait(&stop_signals, nullptr, &poll) > 0) {
      Log(LogLevel::kInfo, "signal", {{"signal", "again: ending the drain delay"}});
      (*server)->EndDrainDelay();
    }
  }
  drain.join();
  return 0;
}

}  // namespace rigless::server
