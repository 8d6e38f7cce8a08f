#include "tests/testing/shared_assets.h"

#include <cstdlib>

namespace rigless::testing {
namespace {

std::optional<std::filesystem::path> FromEnv(const char* name) {
  const char* value = std::getenv(name);
  if (value == nullptr || *value == '\0') return std::nullopt;
  return std::filesystem::path(value);
}

bool LooksShared(const std::filesystem::path& p) {
  return std::filesystem::is_directory(p / "assets") || std::filesystem::is_directory(p / "eval");
}

}  // namespace

std::optional<std::filesystem::path> SharedDir() {
  if (auto env = FromEnv("RIGLESS_SHARED")) {
    if (LooksShared(*env)) return std::filesystem::weakly_canonical(*env);
    return std::nullopt;  // an explicit setting that is wrong must not fall back silently
  }
  std::filesystem::path configured(RIGLESS_SHARED_DIR);
  if (LooksShared(configured)) return std::filesystem::weakly_canonical(configured);
  return std::nullopt;
}

std::string SharedDirCandidates() {
  if (auto env = FromEnv("RIGLESS_SHARED")) return "$RIGLESS_SHARED=" + env->string();
  return std::string(RIGLESS_SHARED_DIR) + " (RIGLESS_SHARED unset)";
}

bool RunningUnderCi() {
  const char* ci = std::getenv("CI");
  return ci != nullptr && std::string(ci) == "true";
}

std::filesystem::path RepoDir() { return std::filesystem::path(RIGLESS_REPO_DIR); }

std::filesystem::path FreshTestDir() {
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) /
                                    ::testing::UnitTest::GetInstance()->current_test_info()->name();
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

}  // namespace rigless::testing
