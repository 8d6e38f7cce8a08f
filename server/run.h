// The whole life of a server process once its flags are parsed (server/flags.h): start,
// wait for SIGTERM or SIGINT, drain, exit. Shared by rigless-server and `rigless serve`.
#pragma once

#include "server/flags.h"

namespace rigless::server {

// Returns the process exit code: 0 after a clean drain, 1 if the server could not start
// (model, TLS files, address). Call it before creating any thread: it blocks SIGTERM and
// SIGINT for the whole process.
int RunServerProcess(const ServerCommandLine& command_line);

}  // namespace rigless::server
