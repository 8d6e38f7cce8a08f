#include "server/log.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>

#include "absl/strings/str_format.h"
#include "absl/synchronization/mutex.h"

namespace rigless::server {
namespace {

std::atomic<int> g_level{static_cast<int>(LogLevel::kInfo)};
// Whole lines only: two threads never interleave their log lines.
ABSL_CONST_INIT absl::Mutex g_mutex(absl::kConstInit);

void AppendJsonString(std::string_view s, std::string* out) {
  out->push_back('"');
  for (unsigned char c : s) {
    switch (c) {
      case '"':
        out->append("\\\"");
        break;
      case '\\':
        out->append("\\\\");
        break;
      case '\n':
        out->append("\\n");
        break;
      case '\r':
        out->append("\\r");
        break;
      case '\t':
        out->append("\\t");
        break;
      default:
        if (c < 0x20) {
          out->append(absl::StrFormat("\\u%04x", c));
        } else {
          out->push_back(static_cast<char>(c));
        }
    }
  }
  out->push_back('"');
}

const char* LevelName(LogLevel level) {
  switch (level) {
    case LogLevel::kDebug:
      return "debug";
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kWarning:
      return "warning";
    case LogLevel::kError:
      return "error";
  }
  return "info";
}

}  // namespace

LogValue::LogValue(double v) : quoted(false) {
  // JSON has no NaN/Inf; write them as strings so the line stays parseable.
  if (std::isfinite(v)) {
    text = absl::StrFormat("%.6g", v);
  } else {
    text = std::isnan(v) ? "\"NaN\"" : (v > 0 ? "\"Inf\"" : "\"-Inf\"");
  }
}

void SetLogLevel(LogLevel level) { g_level.store(static_cast<int>(level)); }

void Log(LogLevel level, std::string_view event,
         std::initializer_list<std::pair<std::string_view, LogValue>> fields) {
  if (static_cast<int>(level) < g_level.load()) return;
  const auto now = std::chrono::system_clock::now();
  const std::time_t seconds = std::chrono::system_clock::to_time_t(now);
  const int millis = static_cast<int>(
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char stamp[32];
  std::strftime(stamp, sizeof(stamp), "%Y-%m-%dT%H:%M:%S", &utc);

  std::string line = absl::StrFormat("{\"ts\":\"%s.%03dZ\",\"level\":\"%s\",\"event\":", stamp,
                                     millis, LevelName(level));
  AppendJsonString(event, &line);
  for (const auto& [key, value] : fields) {
    line.push_back(',');
    AppendJsonString(key, &line);
    line.push_back(':');
    if (value.quoted) {
      AppendJsonString(value.text, &line);
    } else {
      line.append(value.text);
    }
  }
  line.append("}\n");
  absl::MutexLock lock(&g_mutex);
  std::fwrite(line.data(), 1, line.size(), stderr);
  std::fflush(stderr);
}

}  // namespace rigless::server
