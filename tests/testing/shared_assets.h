// Locating ../shared (assets and evaluation cases) from tests.
//
// The shared folder is never copied into the project. Tests find it at
// $RIGLESS_SHARED, else at the CMake-configured RIGLESS_SHARED_DIR (default:
// the folder `shared` beside the checkout). A test that needs it calls
// RIGLESS_REQUIRE_SHARED(): under CI (CI=true) a missing folder is a failure,
// elsewhere the test is skipped with a message saying where it looked.
#pragma once

#include <gtest/gtest.h>

#include <filesystem>
#include <optional>
#include <string>

namespace rigless::testing {

// The shared folder if it exists (it must contain assets/ or eval/).
std::optional<std::filesystem::path> SharedDir();
// Where SharedDir() looks, for messages.
std::string SharedDirCandidates();
// True when the CI environment variable is "true".
bool RunningUnderCi();
// Root of the source checkout (for committed test data such as models/).
std::filesystem::path RepoDir();
// An empty folder for the running test: TempDir()/<test name>, emptied if it exists.
std::filesystem::path FreshTestDir();

}  // namespace rigless::testing

#define RIGLESS_REQUIRE_SHARED()                                                 \
  do {                                                                           \
    if (!::rigless::testing::SharedDir()) {                                      \
      if (::rigless::testing::RunningUnderCi()) {                                \
        FAIL() << "shared assets missing under CI; looked at "                   \
               << ::rigless::testing::SharedDirCandidates();                     \
      }                                                                          \
      GTEST_SKIP() << "shared assets not found (set RIGLESS_SHARED); looked at " \
                   << ::rigless::testing::SharedDirCandidates();                 \
    }                                                                            \
  } while (0)
