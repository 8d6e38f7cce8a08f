// Running a command-line tool of the project as a user would, for tool tests.
#pragma once

#include <gtest/gtest.h>

#include <string>
#include <string_view>

namespace rigless::testing {

struct ToolResult {
  int exit_code = -1;  // -1 if the tool did not exit normally
  std::string output;  // stdout and stderr, interleaved
};

// Runs `binary args` through the shell and captures its output.
ToolResult RunTool(const std::string& binary, const std::string& args);

// Success if the tool exited with `exit_code` and its output contains `says` (anything when
// empty); the failure message has the whole output. EXPECT_TRUE(ExitedWith(r, 2, "--out")).
::testing::AssertionResult ExitedWith(const ToolResult& result, int exit_code,
                                      std::string_view says = {});

}  // namespace rigless::testing
