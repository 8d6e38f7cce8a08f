#include "server/flags.h"

#include <cstdlib>
#include <functional>

#include "absl/strings/ascii.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/strip.h"
#include "core/base/read_file.h"

namespace rigless::server {
namespace {

struct Flag {
  std::string name;
  std::string default_text;
  std::string help;
  // Applies a value; `source` ("--x" or "RIGLESS_X") names it in errors.
  std::function<absl::Status(const std::string& value, const std::string& source,
                             ServerCommandLine* out)>
      apply;
};

template <typename T>
absl::Status ParseInteger(const std::string& value, const std::string& source, T min, T max,
                          T* out) {
  int64_t parsed = 0;
  if (!absl::SimpleAtoi(value, &parsed) || parsed < static_cast<int64_t>(min) ||
      parsed > static_cast<int64_t>(max)) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, "='", value, "': expected an integer in [", min, ", ", max, "]"));
  }
  *out = static_cast<T>(parsed);
  return absl::OkStatus();
}

absl::Status ParseMillis(const std::string& value, const std::string& source,
                         std::chrono::milliseconds* out) {
  double seconds = 0;
  if (!absl::SimpleAtod(value, &seconds) || seconds < 0 || seconds > 86400) {
    return absl::InvalidArgumentError(
        absl::StrCat(source, "='", value, "': expected seconds in [0, 86400]"));
  }
  *out = std::chrono::milliseconds(static_cast<int64_t>(seconds * 1000));
  return absl::OkStatus();
}

absl::Status ParseMebibytes(const std::string& value, const std::string& source, size_t* out) {
  uint64_t mib = 0;
  absl::Status s = ParseInteger<uint64_t>(value, source, 1, uint64_t{1} << 20, &mib);
  if (!s.ok()) return s;
  *out = static_cast<size_t>(mib) << 20;
  return absl::OkStatus();
}

std::vector<Flag> Flags() {
  using S = absl::Status;
  using C = ServerCommandLine;
  auto text = [](auto member) {
    return [member](const std::string& v, const std::string&, C* c) -> S {
      member(c) = v;
      return absl::OkStatus();
    };
  };
  const ServerOptions d;
  return {
      {"listen", d.listen, "gRPC address host:port (port 0: any free port)",
       text([](C* c) -> std::string& { return c->options.listen; })},
      {"metrics-listen", d.metrics_listen,
       "Prometheus endpoint host:port serving GET /metrics; empty turns it off",
       text([](C* c) -> std::string& { return c->options.metrics_listen; })},
      {"model", d.model, "weights file (safetensors) to serve",
       text([](C* c) -> std::string& { return c->options.model; })},
      {"threads", "0", "worker threads running transfers (0: one per CPU core)",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseInteger(v, s, 0, 1024, &c->options.threads);
       }},
      {"queue", std::to_string(d.queue_capacity),
       "tasks that may wait for a worker; beyond it requests get RESOURCE_EXHAUSTED",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseInteger(v, s, 0, 1 << 20, &c->options.queue_capacity);
       }},
      {"prepare-threads", std::to_string(d.prepare.threads),
       "threads preparing meshes (uploads, rebuilds of evicted meshes), apart from the worker "
       "threads",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseInteger(v, s, 1, 256, &c->options.prepare.threads);
       }},
      {"prepare-queue", std::to_string(d.prepare.queue_capacity),
       "mesh preparations that may wait for a thread; beyond it uploads get RESOURCE_EXHAUSTED "
       "(QUEUE_FULL) with a retry hint",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseInteger(v, s, 0, 1 << 20, &c->options.prepare.queue_capacity);
       }},
      {"prepare-timeout", std::to_string(d.prepare.timeout.count() / 1000),
       "seconds a mesh preparation may take from being queued (then DEADLINE_EXCEEDED); 0 = no "
       "limit",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.prepare.timeout);
       }},
      {"cache-upload-mib", std::to_string(d.cache.upload_budget_bytes >> 20),
       "MiB of uploaded Draco bytes kept (LRU) to rebuild evicted meshes",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMebibytes(v, s, &c->options.cache.upload_budget_bytes);
       }},
      {"cache-prepared-mib", std::to_string(d.cache.prepared_budget_bytes >> 20),
       "MiB of prepared meshes kept (LRU; meshes in use are never evicted)",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMebibytes(v, s, &c->options.cache.prepared_budget_bytes);
       }},
      {"max-vertices", std::to_string(d.mesh_limits.max_vertices), "largest mesh accepted",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseInteger(v, s, 3, 100'000'000, &c->options.mesh_limits.max_vertices);
       }},
      {"max-faces", std::to_string(d.mesh_limits.max_faces), "most triangles per mesh",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseInteger(v, s, 1, 200'000'000, &c->options.mesh_limits.max_faces);
       }},
      {"max-upload-mib", std::to_string(d.service.max_upload_bytes >> 20),
       "largest upload (Draco bytes), MiB",
       [](const std::string& v, const std::string& s, C* c) {
         size_t bytes = 0;
         absl::Status st = ParseMebibytes(v, s, &bytes);
         c->options.service.max_upload_bytes = bytes;
         return st;
       }},
      {"max-frames-per-stream", std::to_string(d.service.max_frames_per_stream),
       "most frames one StreamTransfer may carry",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseInteger<uint64_t>(v, s, 1, uint64_t{1} << 40,
                                       &c->options.service.max_frames_per_stream);
       }},
      {"max-streams", std::to_string(d.service.max_concurrent_streams),
       "most StreamTransfer calls open at once",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseInteger(v, s, 1, 1 << 20, &c->options.service.max_concurrent_streams);
       }},
      {"drain-delay", std::to_string(d.drain_delay.count() / 1000),
       "seconds after SIGTERM during which new calls are still accepted while health says "
       "NOT_SERVING, so that a proxy stops routing here first (longer than its health checks "
       "take to notice); a second signal ends it",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.drain_delay);
       }},
      {"grace", "30",
       "seconds in-flight calls may finish after the drain delay before they are cancelled",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.grace);
       }},
      {"max-connection-age", "300",
       "seconds after which a connection takes no new calls (GOAWAY: clients reconnect and "
       "rebalance); the calls running on it finish; 0 = never",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.max_connection_age);
       }},
      {"first-message-timeout", "10",
       "seconds a new connection has for its handshake and a stream or upload for its header; "
       "then it is cancelled (0 = no limit)",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.service.first_message_timeout);
       }},
      {"idle-timeout", "60",
       "seconds a started stream or upload may wait for the client's next message, or for the "
       "client to read an answer, before it is cancelled (0 = no limit)",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.service.idle_timeout);
       }},
      {"upload-timeout", "300", "seconds one UploadMesh may take in all (0 = no limit)",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.service.upload_timeout);
       }},
      {"keepalive-time", "60",
       "seconds without traffic after which the server pings a connection (0 = never)",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.keepalive_time);
       }},
      {"keepalive-timeout", "20",
       "seconds a ping may go unanswered before the connection (a vanished client) is closed",
       [](const std::string& v, const std::string& s, C* c) {
         return ParseMillis(v, s, &c->options.keepalive_timeout);
       }},
      {"max-message-mib", std::to_string(d.max_message_bytes >> 20),
       "largest gRPC message received or sent, MiB (bigger ones get RESOURCE_EXHAUSTED)",
       [](const std::string& v, const std::string& s, C* c) -> S {
         uint64_t mib = 0;
         absl::Status st = ParseInteger<uint64_t>(v, s, 1, 1024, &mib);
         c->options.max_message_bytes = static_cast<size_t>(mib) << 20;
         return st;
       }},
      {"replica", "(host name)", "name of this replica in responses and logs",
       text([](C* c) -> std::string& { return c->options.service.replica; })},
      {"tls-cert", "", "PEM certificate chain: serve TLS (with --tls-key)",
       text([](C* c) -> std::string& { return c->options.tls_cert; })},
      {"tls-key", "", "PEM private key of --tls-cert",
       text([](C* c) -> std::string& { return c->options.tls_key; })},
      {"tls-client-ca", "", "PEM CA bundle: require and verify client certificates (mTLS)",
       text([](C* c) -> std::string& { return c->options.tls_client_ca; })},
      {"auth-token-file", "",
       "file holding the bearer token clients must send (authorization: Bearer <token>); the "
       "token is never logged",
       [](const std::string& v, const std::string& s, C* c) -> S {
         absl::StatusOr<std::string> bytes = ReadFileBytes(v, "token file");
         if (!bytes.ok()) {
           return absl::InvalidArgumentError(absl::StrCat(s, ": ", bytes.status().message()));
         }
         std::string token(absl::StripAsciiWhitespace(*bytes));
         if (token.empty())
           return absl::InvalidArgumentError(absl::StrCat(s, ": '", v, "' is empty"));
         c->options.service.auth_token = token;
         return absl::OkStatus();
       }},
      {"log-level", "info", "debug | info | warning | error",
       [](const std::string& v, const std::string& s, C* c) -> S {
         if (!ParseLogLevel(v, &c->log_level)) {
           return absl::InvalidArgumentError(
               absl::StrCat(s, "='", v, "': expected debug, info, warning or error"));
         }
         return absl::OkStatus();
       }},
  };
}

std::string EnvName(const std::string& flag) {
  std::string name = "RIGLESS_" + absl::AsciiStrToUpper(flag);
  for (char& ch : name) {
    if (ch == '-') ch = '_';
  }
  return name;
}

}  // namespace

absl::StatusOr<ServerCommandLine> ParseServerFlags(const std::vector<std::string>& args) {
  ServerCommandLine out;
  const std::vector<Flag> flags = Flags();
  for (const Flag& flag : flags) {
    const std::string env = EnvName(flag.name);
    if (const char* value = std::getenv(env.c_str()); value != nullptr && *value != '\0') {
      absl::Status s = flag.apply(value, env, &out);
      if (!s.ok()) return s;
    }
  }
  for (size_t i = 0; i < args.size(); ++i) {
    std::string arg = args[i];
    if (arg == "--help" || arg == "-h") {
      out.help = true;
      continue;
    }
    if (arg.rfind("--", 0) != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("unexpected argument '", arg, "' (see --help)"));
    }
    std::string name = arg.substr(2), value;
    bool has_value = false;
    if (size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_value = true;
    }
    const Flag* flag = nullptr;
    for (const Flag& f : flags) {
      if (f.name == name) flag = &f;
    }
    if (flag == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat("unknown flag --", name, " (see --help)"));
    }
    if (!has_value) {
      if (i + 1 >= args.size()) {
        return absl::InvalidArgumentError(absl::StrCat("--", name, " needs a value"));
      }
      value = args[++i];
    }
    absl::Status s = flag->apply(value, "--" + name, &out);
    if (!s.ok()) return s;
  }
  return out;
}

std::string ServerFlagsHelp(const std::string& program) {
  std::string text = absl::StrCat(
      "usage: ", program, " [flags]\n\n",
      "Serves rigless.v1.Retarget (pose transfer) over gRPC, with grpc.health.v1, server\n"
      "reflection and Prometheus metrics. SIGTERM/SIGINT: health turns NOT_SERVING, new calls\n"
      "are still accepted for --drain-delay seconds (a second signal ends that), then refused;\n"
      "calls in flight get --grace seconds to finish, then the server exits. Logs are JSON\n"
      "lines on stderr. Every flag can also be set through the environment variable shown.\n"
      "\nflags:\n");
  for (const Flag& flag : Flags()) {
    absl::StrAppend(&text, absl::StrFormat("  --%-24s %s\n", flag.name + "=VALUE", flag.help));
    absl::StrAppend(&text, absl::StrFormat("  %-26s env %s, default '%s'\n", "", EnvName(flag.name),
                                           flag.default_text));
  }
  return text;
}

}  // namespace rigless::server
