#include "server/flags.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

namespace rigless::server {
namespace {

TEST(ServerFlagsTest, FlagsOverrideEnvironmentOverrideDefaults) {
  setenv("RIGLESS_THREADS", "3", 1);
  setenv("RIGLESS_MAX_STREAMS", "5", 1);
  absl::StatusOr<ServerCommandLine> parsed =
      ParseServerFlags({"--max-streams=7", "--listen", "127.0.0.1:0", "--grace=2.5"});
  unsetenv("RIGLESS_THREADS");
  unsetenv("RIGLESS_MAX_STREAMS");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->options.threads, 3);
  EXPECT_EQ(parsed->options.service.max_concurrent_streams, 7);
  EXPECT_EQ(parsed->options.listen, "127.0.0.1:0");
  EXPECT_EQ(parsed->options.grace.count(), 2500);
  EXPECT_EQ(parsed->options.queue_capacity, ServerOptions().queue_capacity);
}

TEST(ServerFlagsTest, ErrorsNameTheFlag) {
  absl::StatusOr<ServerCommandLine> unknown = ParseServerFlags({"--colour=red"});
  ASSERT_FALSE(unknown.ok());
  EXPECT_NE(unknown.status().message().find("--colour"), std::string::npos);

  absl::StatusOr<ServerCommandLine> bad = ParseServerFlags({"--threads=many"});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("--threads"), std::string::npos) << bad.status();
  EXPECT_NE(bad.status().message().find("many"), std::string::npos) << bad.status();

  // A variable's value is checked like the flag's.
  setenv("RIGLESS_QUEUE", "-4", 1);
  absl::StatusOr<ServerCommandLine> env = ParseServerFlags({});
  unsetenv("RIGLESS_QUEUE");
  ASSERT_FALSE(env.ok());
  EXPECT_NE(env.status().message().find("--queue"), std::string::npos) << env.status();

  EXPECT_FALSE(ParseServerFlags({"--model"}).ok());  // missing value
  // `--name=` is an empty value, not a request for the next argument.
  absl::StatusOr<ServerCommandLine> empty = ParseServerFlags({"--metrics-listen=", "--threads=3"});
  ASSERT_TRUE(empty.ok()) << empty.status();
  EXPECT_EQ(empty->options.metrics_listen, "");
  EXPECT_EQ(empty->options.threads, 3);
  EXPECT_FALSE(ParseServerFlags({"stray"}).ok());  // no positional arguments
}

TEST(ServerFlagsTest, TokenComesFromAFileAndIsTrimmed) {
  const std::string path = ::testing::TempDir() + "/token";
  std::ofstream(path) << "  s3cret\n";
  absl::StatusOr<ServerCommandLine> parsed = ParseServerFlags({"--auth-token-file=" + path});
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->options.service.auth_token, "s3cret");
  EXPECT_FALSE(ParseServerFlags({"--auth-token-file=/nonexistent/token"}).ok());
}

TEST(ServerFlagsTest, DrainAndPreparationLimits) {
  const ServerOptions d;
  EXPECT_EQ(d.drain_delay.count(), 6'000);
  EXPECT_EQ(d.prepare.threads, 1);
  EXPECT_EQ(d.prepare.queue_capacity, 16);
  EXPECT_EQ(d.prepare.timeout.count(), 120'000);
  absl::StatusOr<ServerCommandLine> parsed = ParseServerFlags(
      {"--drain-delay=2.5", "--prepare-threads=3", "--prepare-queue", "0", "--prepare-timeout=0"});
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->options.drain_delay.count(), 2'500);
  EXPECT_EQ(parsed->options.prepare.threads, 3);
  EXPECT_EQ(parsed->options.prepare.queue_capacity, 0);
  EXPECT_EQ(parsed->options.prepare.timeout.count(), 0);
  EXPECT_FALSE(ParseServerFlags({"--prepare-threads=0"}).ok());
  const std::string help = ServerFlagsHelp("rigless-server");
  for (const char* flag : {"--drain-delay", "--prepare-threads", "--prepare-queue",
                           "--prepare-timeout", "RIGLESS_DRAIN_DELAY"}) {
    EXPECT_NE(help.find(flag), std::string::npos) << flag;
  }
}

TEST(ServerFlagsTest, ClientDeadlinesAndMessageSize) {
  const ServerOptions d;
  EXPECT_EQ(d.service.first_message_timeout.count(), 10'000);
  EXPECT_EQ(d.service.idle_timeout.count(), 60'000);
  EXPECT_EQ(d.service.upload_timeout.count(), 300'000);
  EXPECT_EQ(d.max_message_bytes, size_t{64} << 20);
  setenv("RIGLESS_IDLE_TIMEOUT", "2.5", 1);
  absl::StatusOr<ServerCommandLine> parsed =
      ParseServerFlags({"--first-message-timeout=0.5", "--upload-timeout=0", "--keepalive-time=7",
                        "--keepalive-timeout=3", "--max-message-mib=8"});
  unsetenv("RIGLESS_IDLE_TIMEOUT");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  EXPECT_EQ(parsed->options.service.first_message_timeout.count(), 500);
  EXPECT_EQ(parsed->options.service.idle_timeout.count(), 2500);
  EXPECT_EQ(parsed->options.service.upload_timeout.count(), 0);
  EXPECT_EQ(parsed->options.keepalive_time.count(), 7000);
  EXPECT_EQ(parsed->options.keepalive_timeout.count(), 3000);
  EXPECT_EQ(parsed->options.max_message_bytes, size_t{8} << 20);
  EXPECT_FALSE(ParseServerFlags({"--max-message-mib=0"}).ok());
  EXPECT_FALSE(ParseServerFlags({"--idle-timeout=-1"}).ok());
}

TEST(ServerFlagsTest, HelpListsEveryFlagWithItsVariable) {
  const std::string help = ServerFlagsHelp("rigless-server");
  for (const char* needle :
       {"--listen", "RIGLESS_LISTEN", "--metrics-listen", "--tls-client-ca", "--auth-token-file",
        "RIGLESS_CACHE_PREPARED_MIB", "--grace", "--first-message-timeout", "RIGLESS_IDLE_TIMEOUT",
        "--upload-timeout", "--keepalive-time", "--keepalive-timeout", "--max-message-mib"}) {
    EXPECT_NE(help.find(needle), std::string::npos) << needle;
  }
}

TEST(ServerFlagsTest, HelpShowsTheDefaultsOfServerOptions) {
  // The defaults --help prints are read from ServerOptions, not written beside it.
  const std::string help = ServerFlagsHelp("rigless-server");
  const ServerOptions d;
  // A flag's line: "--name TYPE[:range]=DEFAULT (Env:RIGLESS_...)".
  auto shown_default = [&help](const std::string& flag) -> std::string {
    const size_t at = help.find("\n  " + flag + " ");
    if (at == std::string::npos) return "(no " + flag + ")";
    const size_t env = help.find(" (Env:", at);
    const size_t eq = help.rfind('=', env);
    if (env == std::string::npos || eq == std::string::npos || eq < at) return "(no default)";
    return help.substr(eq + 1, env - eq - 1);
  };
  EXPECT_EQ(shown_default("--drain-delay"), std::to_string(d.drain_delay.count() / 1000)) << help;
  EXPECT_EQ(shown_default("--max-streams"), std::to_string(d.service.max_concurrent_streams));
  EXPECT_EQ(shown_default("--cache-prepared-mib"),
            std::to_string(d.cache.prepared_budget_bytes >> 20));
  EXPECT_EQ(shown_default("--listen"), d.listen);
  EXPECT_TRUE(ParseServerFlags({"--log-level=warning"}).ok());
  EXPECT_EQ(ParseServerFlags({"--log-level=warning"})->log_level, LogLevel::kWarning);
  EXPECT_FALSE(ParseServerFlags({"--log-level=loud"}).ok());
}

}  // namespace
}  // namespace rigless::server
