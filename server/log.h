// Structured logs of the server: one JSON object per line on stderr, e.g.
//   {"ts":"2026-12-13T13:40:02.114Z","level":"info","event":"stream_done","frames":24,...}
// so that log collectors (Loki, Cloud Logging, jq) parse them without patterns. Never
// pass secrets (the bearer token) or mesh bytes; mesh ids are fine.
#pragma once

#include <initializer_list>
#include <string>
#include <string_view>
#include <utility>

namespace rigless::server {

enum class LogLevel { kDebug, kInfo, kWarning, kError };

// A field value, already formatted: strings are quoted and escaped by Log, numbers are
// written as given.
struct LogValue {
  LogValue(std::string_view s) : text(s), quoted(true) {}            // NOLINT: implicit on purpose
  LogValue(const char* s) : text(s), quoted(true) {}                 // NOLINT
  LogValue(const std::string& s) : text(s), quoted(true) {}          // NOLINT
  LogValue(double v);                                                // NOLINT
  LogValue(long long v) : text(std::to_string(v)), quoted(false) {}  // NOLINT
  LogValue(unsigned long long v) : text(std::to_string(v)), quoted(false) {}  // NOLINT
  LogValue(long v) : text(std::to_string(v)), quoted(false) {}                // NOLINT
  LogValue(unsigned long v) : text(std::to_string(v)), quoted(false) {}       // NOLINT
  LogValue(int v) : text(std::to_string(v)), quoted(false) {}                 // NOLINT
  LogValue(unsigned v) : text(std::to_string(v)), quoted(false) {}            // NOLINT
  LogValue(bool v) : text(v ? "true" : "false"), quoted(false) {}             // NOLINT
  std::string text;
  bool quoted;
};

// Lines below this level are dropped. Default kInfo. Thread-safe.
void SetLogLevel(LogLevel level);

// Writes one line atomically (a mutex keeps concurrent lines whole). Thread-safe.
void Log(LogLevel level, std::string_view event,
         std::initializer_list<std::pair<std::string_view, LogValue>> fields = {});

}  // namespace rigless::server
