// Running a command-line tool of the project as a user would, for tool tests.
#pragma once

#include <string>

namespace rigless::testing {

struct ToolResult {
  int exit_code = -1;  // -1 if the tool did not exit normally
  std::string output;  // stdout and stderr, interleaved
};

// Runs `binary args` through the shell and captures its output.
ToolResult RunTool(const std::string& binary, const std::string& args);

}  // namespace rigless::testing
