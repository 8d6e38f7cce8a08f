// rigless-server: the pose-transfer service (see --help and docs/service.md).
#include <string>
#include <vector>

#include "server/run.h"

int main(int argc, char** argv) {
  return rigless::server::RunServerProcess("rigless-server",
                                           std::vector<std::string>(argv + 1, argv + argc));
}
