#include "server/flags.h"

#include <map>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "core/base/read_file.h"

namespace rigless::server {
namespace {

constexpr char kDescription[] =
    "Serves rigless.v1.Retarget (pose transfer) over gRPC, with grpc.health.v1, server\n"
    "reflection and Prometheus metrics. SIGTERM/SIGINT: health turns NOT_SERVING, new calls\n"
    "are still accepted for --drain-delay seconds (a second signal ends that), then refused;\n"
    "calls in flight get --grace seconds to finish, then the server exits. Logs are JSON\n"
    "lines on stderr. Every flag can also be set through the environment variable shown.";

// Every flag reads its RIGLESS_* variable when it is not on the command line.
CLI::Option* Env(CLI::Option* option) {
  return option->envname(cli::EnvName(option->get_single_name()));
}

template <typename T>
CLI::Option* AddInteger(CLI::App& app, const std::string& name, T* field, T min, T max,
                        const std::string& help) {
  return Env(
      app.add_option(name, *field, help)->capture_default_str()->check(CLI::Range(min, max)));
}

CLI::Option* AddText(CLI::App& app, const std::string& name, std::string* field,
                     const std::string& help) {
  return Env(app.add_option(name, *field, help)->capture_default_str());
}

}  // namespace

void AddServerFlags(CLI::App& app, ServerCommandLine* out) {
  app.description(kDescription);
  ServerOptions& o = out->options;
  AddText(app, "--listen", &o.listen, "gRPC address host:port (port 0: any free port)");
  AddText(app, "--metrics-listen", &o.metrics_listen,
          "Prometheus endpoint IPv4-host:port serving GET /metrics; empty turns it off");
  AddText(app, "--model", &o.model, "weights file (safetensors) to serve");
  AddInteger(app, "--threads", &o.threads, 0, 1024,
             "worker threads running transfers (0: one per CPU core)");
  AddInteger(app, "--queue", &o.queue_capacity, 0, 1 << 20,
             "tasks that may wait for a worker; beyond it requests get RESOURCE_EXHAUSTED");
  AddInteger(app, "--prepare-threads", &o.prepare.threads, 1, 256,
             "threads preparing meshes (uploads, rebuilds of evicted meshes), apart from the "
             "worker threads");
  AddInteger(app, "--prepare-queue", &o.prepare.queue_capacity, 0, 1 << 20,
             "mesh preparations that may wait for a thread; beyond it uploads get "
             "RESOURCE_EXHAUSTED (QUEUE_FULL) with a retry hint");
  Env(cli::AddSeconds(app, "--prepare-timeout", &o.prepare.timeout,
                      "seconds a mesh preparation may take from being queued (then "
                      "DEADLINE_EXCEEDED); 0 = no limit"));
  Env(cli::AddMebibytes(app, "--cache-upload-mib", &o.cache.upload_budget_bytes,
                        "MiB of uploaded Draco bytes kept (LRU) to rebuild evicted meshes",
                        uint64_t{1} << 20));
  Env(cli::AddMebibytes(app, "--cache-prepared-mib", &o.cache.prepared_budget_bytes,
                        "MiB of prepared meshes kept (LRU; meshes in use are never evicted)",
                        uint64_t{1} << 20));
  AddInteger(app, "--max-vertices", &o.mesh_limits.max_vertices, 3, 100'000'000,
             "largest mesh accepted");
  AddInteger(app, "--max-faces", &o.mesh_limits.max_faces, 1, 200'000'000,
             "most triangles per mesh");
  Env(cli::AddMebibytes(app, "--max-upload-mib", &o.service.max_upload_bytes,
                        "largest upload (Draco bytes), MiB", uint64_t{1} << 20));
  AddInteger<uint64_t>(app, "--max-frames-per-stream", &o.service.max_frames_per_stream, 1,
                       uint64_t{1} << 40, "most frames one StreamTransfer may carry");
  AddInteger(app, "--max-streams", &o.service.max_concurrent_streams, 1, 1 << 20,
             "most StreamTransfer calls open at once");
  Env(cli::AddSeconds(app, "--drain-delay", &o.drain_delay,
                      "seconds after SIGTERM during which new calls are still accepted while "
                      "health says NOT_SERVING, so that a proxy stops routing here first (longer "
                      "than its health checks take to notice); a second signal ends it"));
  Env(cli::AddSeconds(app, "--grace", &o.grace,
                      "seconds in-flight calls may finish after the drain delay before they are "
                      "cancelled"));
  Env(cli::AddSeconds(app, "--max-connection-age", &o.max_connection_age,
                      "seconds after which a connection takes no new calls (GOAWAY: clients "
                      "reconnect and rebalance); the calls running on it finish; 0 = never"));
  Env(cli::AddSeconds(app, "--first-message-timeout", &o.service.first_message_timeout,
                      "seconds a new connection has for its handshake and a stream or upload for "
                      "its header; then it is cancelled (0 = no limit)"));
  Env(cli::AddSeconds(app, "--idle-timeout", &o.service.idle_timeout,
                      "seconds a started stream or upload may wait for the client's next message, "
                      "or for the client to read an answer, before it is cancelled (0 = no "
                      "limit)"));
  Env(cli::AddSeconds(app, "--upload-timeout", &o.service.upload_timeout,
                      "seconds one UploadMesh may take in all (0 = no limit)"));
  Env(cli::AddSeconds(app, "--keepalive-time", &o.keepalive_time,
                      "seconds without traffic after which the server pings a connection (0 = "
                      "never)"));
  Env(cli::AddSeconds(app, "--keepalive-timeout", &o.keepalive_timeout,
                      "seconds a ping may go unanswered before the connection (a vanished client) "
                      "is closed"));
  Env(cli::AddMebibytes(app, "--max-message-mib", &o.max_message_bytes,
                        "largest gRPC message received or sent, MiB (bigger ones get "
                        "RESOURCE_EXHAUSTED)",
                        1024));
  AddText(app, "--replica", &o.service.replica,
          "name of this replica in responses and logs (default: the host name)");
  AddText(app, "--tls-cert", &o.tls_cert, "PEM certificate chain: serve TLS (with --tls-key)");
  AddText(app, "--tls-key", &o.tls_key, "PEM private key of --tls-cert");
  AddText(app, "--tls-client-ca", &o.tls_client_ca,
          "PEM CA bundle: require and verify client certificates (mTLS)");
  Env(app.add_option_function<std::string>(
             "--auth-token-file",
             [&o](const std::string& path) {
               absl::StatusOr<std::string> bytes = ReadFileBytes(path, "token file");
               if (!bytes.ok()) {
                 throw CLI::ValidationError("--auth-token-file",
                                            std::string(bytes.status().message()));
               }
               std::string token(absl::StripAsciiWhitespace(*bytes));
               if (token.empty()) {
                 throw CLI::ValidationError("--auth-token-file", "'" + path + "' is empty");
               }
               o.service.auth_token = token;
             },
             "file holding the bearer token clients must send (authorization: Bearer <token>); "
             "the token is never logged")
          ->type_name("FILE"));
  static const std::map<std::string, LogLevel> kLevels = {{"debug", LogLevel::kDebug},
                                                          {"info", LogLevel::kInfo},
                                                          {"warning", LogLevel::kWarning},
                                                          {"error", LogLevel::kError}};
  Env(app.add_option("--log-level", out->log_level, "debug | info | warning | error")
          ->transform(CLI::CheckedTransformer(kLevels, CLI::ignore_case))
          ->default_str("info"));
}

absl::StatusOr<ServerCommandLine> ParseServerFlags(const std::vector<std::string>& args) {
  ServerCommandLine out;
  CLI::App app;
  AddServerFlags(app, &out);
  std::vector<std::string> reversed = cli::ForParse(args);
  try {
    app.parse(reversed);
  } catch (const CLI::ParseError& e) {
    return absl::InvalidArgumentError(e.what());
  }
  return out;
}

std::string ServerFlagsHelp(const std::string& program) {
  ServerCommandLine defaults;
  CLI::App app("", program);
  AddServerFlags(app, &defaults);
  return app.help();
}

}  // namespace rigless::server
