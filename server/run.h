// The whole life of a server process: flags and environment, start, wait for SIGTERM or
// SIGINT, drain, exit. Shared by rigless-server and `rigless serve`.
#pragma once

#include <string>
#include <vector>

namespace rigless::server {

// `args` excludes the program name. Returns the process exit code: 0 after a clean
// drain, 1 if the server could not start (model, TLS files, address), 2 for bad flags.
// Call it before creating any thread: it blocks SIGTERM/SIGINT for the whole process.
int RunServerProcess(const std::string& program, const std::vector<std::string>& args);

}  // namespace rigless::server
