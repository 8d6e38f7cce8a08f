#include "tests/testing/run_tool.h"

#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace rigless::testing {

ToolResult RunTool(const std::string& binary, const std::string& args) {
  static std::atomic<int> counter{0};
  const std::filesystem::path log =
      std::filesystem::temp_directory_path() /
      ("rigless_tool_" + std::to_string(::getpid()) + "_" + std::to_string(counter++) + ".log");
  const std::string cmd = binary + " " + args + " >" + log.string() + " 2>&1";
  const int status = std::system(cmd.c_str());
  ToolResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  r.output = ss.str();
  std::filesystem::remove(log);
  return r;
}

::testing::AssertionResult ExitedWith(const ToolResult& result, int exit_code,
                                      std::string_view says) {
  if (result.exit_code != exit_code) {
    return ::testing::AssertionFailure()
           << "exit code " << result.exit_code << ", expected " << exit_code << "; output:\n"
           << result.output;
  }
  if (result.output.find(says) == std::string::npos) {
    return ::testing::AssertionFailure() << "the output does not say '" << says << "':\n"
                                         << result.output;
  }
  return ::testing::AssertionSuccess();
}

}  // namespace rigless::testing
