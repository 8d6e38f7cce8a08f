#include "server/server.h"

#include <arpa/inet.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <netinet/in.h>
#include <prometheus/exposer.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "core/base/read_file.h"
#include "core/base/status_macros.h"
#include "core/base/version.h"
#include "core/codec/content_hash.h"
#include "core/codec/draco_codec.h"
#include "core/model/weights.h"
#include "core/simd/simd_kernels.h"
#include "server/log.h"

namespace rigless::server {
namespace {

std::string HostName() {
  char name[256] = {};
  if (gethostname(name, sizeof(name) - 1) != 0) return "rigless";
  return name;
}

// Why gRPC could not listen on `address` (it reports no reason): binding it ourselves
// tells. Only for the message; an IPv4 host:port (what deployments use) is checked,
// anything else gets a generic reason.
std::string ListenFailure(const std::string& address) {
  const size_t colon = address.rfind(':');
  int port = 0;
  in_addr host{};
  if (colon == std::string::npos || !absl::SimpleAtoi(address.substr(colon + 1), &port) ||
      inet_pton(AF_INET, address.substr(0, colon).c_str(), &host) != 1) {
    return "the address is in use or cannot be bound";
  }
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "the address cannot be bound";
  const int one = 1;
  setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));  // as gRPC binds
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr = host;
  const int result = bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof(a));
  const int error = errno;
  close(fd);
  if (result == 0) return "the address cannot be bound";
  if (error == EADDRINUSE) {
    return "address already in use (another server listens on this port?)";
  }
  return std::strerror(error);
}

// The Prometheus endpoint (prometheus-cpp's pull exposer: GET /metrics) on `address`.
// civetweb reports a failed bind only as an exception without the reason: binding the
// address ourselves tells it.
absl::StatusOr<std::unique_ptr<prometheus::Exposer>> StartExposer(const std::string& address) {
  try {
    // Four threads and a request timeout: a client that connects and sends nothing, or reads
    // slowly, holds one thread for at most 5 s and never blocks Prometheus' scrapes.
    return std::make_unique<prometheus::Exposer>(std::vector<std::string>{
        "listening_ports", address, "num_threads", "4", "request_timeout_ms", "5000"});
  } catch (const std::exception&) {
    return absl::UnavailableError(
        absl::StrCat("cannot serve metrics on '", address, "': ", ListenFailure(address)));
  }
}

}  // namespace

struct RiglessServer::Parts {
  std::unique_ptr<Retargeter> retargeter;
  std::unique_ptr<WorkerPool> pool;
  std::unique_ptr<MeshCache> cache;
  std::unique_ptr<ServiceMetrics> metrics;
  // Destroyed before the cache it prepares into and the metrics its observer reports to
  // (its threads finish what is queued first); the scrapes that read it stop with the
  // exposer, destroyed earlier still.
  std::unique_ptr<PrepareQueue> prepare;
  std::unique_ptr<RetargetService> service;
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<prometheus::Exposer> exposer;
  int metrics_port = 0;
  absl::Mutex shutdown_mutex;
  bool shut_down ABSL_GUARDED_BY(shutdown_mutex) = false;
  // The drain delay's wait, which EndDrainDelay cuts short.
  absl::Mutex delay_mutex;
  bool end_delay ABSL_GUARDED_BY(delay_mutex) = false;
};

RiglessServer::RiglessServer(ServerOptions options)
    : options_(std::move(options)), parts_(std::make_unique<Parts>()) {}

// No drain delay here: a server destroyed without a SIGTERM (tests, the CLI's in-process
// server) has no proxy to wait for.
RiglessServer::~RiglessServer() { Shutdown(std::chrono::milliseconds(0), options_.grace); }

int RiglessServer::metrics_port() const { return parts_->metrics_port; }

absl::StatusOr<std::unique_ptr<RiglessServer>> RiglessServer::Start(const ServerOptions& options) {
  std::unique_ptr<RiglessServer> self(new RiglessServer(options));
  Parts& p = *self->parts_;
  ServerOptions& o = self->options_;
  if (o.service.replica.empty()) o.service.replica = HostName();

  // The model first: a server with a bad model never listens, so health is never SERVING.
  RIGLESS_ASSIGN_OR_RETURN(std::string weights_bytes, ReadFileBytes(o.model, "model"));
  absl::StatusOr<PoseTransferNetwork> network = PoseTransferNetwork::Load(o.model);
  if (!network.ok()) {
    return absl::Status(network.status().code(),
                        absl::StrCat("model '", o.model, "': ", network.status().message()));
  }
  auto shared_network = std::make_shared<const PoseTransferNetwork>(*std::move(network));
  RetargeterOptions retargeter_options;
  retargeter_options.limits = o.mesh_limits;
  RIGLESS_ASSIGN_OR_RETURN(p.retargeter, Retargeter::Create(shared_network, retargeter_options));

  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  p.pool = std::make_unique<WorkerPool>(o.threads > 0 ? o.threads : static_cast<int>(cores),
                                        o.queue_capacity);
  const Retargeter* retargeter = p.retargeter.get();
  const MeshLimits limits = o.mesh_limits;
  // The builder reports its stages through `parts`, whose metrics exist once serving starts
  // (Parts lives on the heap for the server's lifetime, so the pointer stays valid).
  Parts* parts = &p;
  auto hook = o.prepare_hook;
  p.cache = std::make_unique<MeshCache>(
      o.cache,
      [retargeter, limits, parts, hook](
          const std::string& id, const std::string& bytes,
          const PrepareControl& control) -> absl::StatusOr<std::shared_ptr<const PreparedMesh>> {
        if (hook) RIGLESS_RETURN_IF_ERROR(hook(id, control));
        RIGLESS_RETURN_IF_ERROR(control.Check());
        const auto start = std::chrono::steady_clock::now();
        RIGLESS_ASSIGN_OR_RETURN(Mesh mesh, DecodeDraco(bytes));
        const auto decoded = std::chrono::steady_clock::now();
        const std::string name = absl::StrCat("mesh ", id.substr(0, 12));
        if (mesh.num_vertices() > limits.max_vertices || mesh.num_faces() > limits.max_faces) {
          return absl::InvalidArgumentError(
              absl::StrCat(name, " has ", mesh.num_vertices(), " vertices and ", mesh.num_faces(),
                           " faces; this server accepts at most ", limits.max_vertices, " and ",
                           limits.max_faces));
        }
        absl::StatusOr<std::shared_ptr<const PreparedMesh>> prepared =
            retargeter->PrepareMesh(std::move(mesh), name, control);
        if (parts->metrics != nullptr) {
          using Seconds = std::chrono::duration<double>;
          parts->metrics->Stage("decode", Seconds(decoded - start).count());
          parts->metrics->Stage("prepare",
                                Seconds(std::chrono::steady_clock::now() - decoded).count());
        }
        return prepared;
      });

  p.prepare = std::make_unique<PrepareQueue>(
      p.cache.get(), o.prepare,
      [parts](PrepareResult result, double queue_seconds, double build_seconds) {
        if (parts->metrics != nullptr)
          parts->metrics->Prepare(result, queue_seconds, build_seconds);
      });

  const std::string weights_sha = Sha256Hex(weights_bytes);
  p.metrics = std::make_unique<ServiceMetrics>(
      ModelLabels{kVersion, weights_sha, std::string(kWeightsFormatVersion)}, p.cache.get(),
      p.pool.get(), p.prepare.get());

  v1::ModelInfo info;
  info.set_server_version(kVersion);
  info.set_weights_format(std::string(kWeightsFormatVersion));
  info.set_weights_sha256(weights_sha);
  info.set_model_config_json(ModelConfigToJson(shared_network->config()));
  info.set_num_parts(static_cast<uint32_t>(shared_network->num_parts()));
  info.set_proxy_face_budget(static_cast<uint32_t>(p.retargeter->proxy_max_faces()));
  v1::Limits* l = info.mutable_limits();
  l->set_max_vertices(static_cast<uint32_t>(o.mesh_limits.max_vertices));
  l->set_max_faces(static_cast<uint32_t>(o.mesh_limits.max_faces));
  l->set_max_upload_bytes(o.service.max_upload_bytes);
  l->set_max_frames_per_stream(o.service.max_frames_per_stream);
  l->set_max_concurrent_streams(static_cast<uint32_t>(o.service.max_concurrent_streams));
  info.set_replica(o.service.replica);
  p.service = std::make_unique<RetargetService>(p.retargeter.get(), p.cache.get(), p.pool.get(),
                                                p.prepare.get(), p.metrics.get(), o.service, info);

  std::shared_ptr<grpc::ServerCredentials> credentials = grpc::InsecureServerCredentials();
  if (!o.tls_cert.empty() || !o.tls_key.empty()) {
    if (o.tls_cert.empty() || o.tls_key.empty()) {
      return absl::InvalidArgumentError("TLS needs both --tls-cert and --tls-key");
    }
    grpc::SslServerCredentialsOptions ssl;
    grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
    RIGLESS_ASSIGN_OR_RETURN(pair.cert_chain, ReadFileBytes(o.tls_cert, "TLS certificate"));
    RIGLESS_ASSIGN_OR_RETURN(pair.private_key, ReadFileBytes(o.tls_key, "TLS key"));
    ssl.pem_key_cert_pairs.push_back(pair);
    if (!o.tls_client_ca.empty()) {
      RIGLESS_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadFileBytes(o.tls_client_ca, "TLS client CA"));
      ssl.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    credentials = grpc::SslServerCredentials(ssl);
  } else if (!o.tls_client_ca.empty()) {
    return absl::InvalidArgumentError("--tls-client-ca needs --tls-cert and --tls-key");
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(o.listen, credentials, &self->port_);
  // gRPC binds with SO_REUSEPORT by default, so a second server started on a port in use
  // would share it silently and take new connections from the first. Refuse instead.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.RegisterService(p.service.get());
  // Uploads are chunked at ≤ 1 MiB; frames of a 2M-vertex mesh in float32 reach 24 MB.
  // Bigger messages are refused by gRPC (RESOURCE_EXHAUSTED) before they are buffered.
  builder.SetMaxReceiveMessageSize(static_cast<int>(o.max_message_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(o.max_message_bytes));
  if (o.keepalive_time.count() > 0) {
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS,
                               static_cast<int>(o.keepalive_time.count()));
    builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS,
                               static_cast<int>(o.keepalive_timeout.count()));
    // Keep pinging a connection whose stream is quiet (a pending read sends no data).
    builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  }
  // A connection that has not finished its (TLS and) HTTP/2 handshake by then is closed,
  // like a call that sends no first message.
  if (o.service.first_message_timeout.count() > 0) {
    builder.AddChannelArgument(GRPC_ARG_SERVER_HANDSHAKE_TIMEOUT_MS,
                               static_cast<int>(o.service.first_message_timeout.count()));
  }
  if (o.max_connection_age.count() > 0) {
    // Only the age: GRPC_ARG_MAX_CONNECTION_AGE_GRACE_MS stays gRPC's default, unlimited,
    // so an aged connection takes no new calls but its running streams finish (a bounded
    // grace cut streams longer than age + grace, and clients without resume saw an error).
    builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_AGE_MS,
                               static_cast<int>(o.max_connection_age.count()));
  }
  p.server = builder.BuildAndStart();
  if (p.server == nullptr || self->port_ == 0) {
    return absl::UnavailableError(
        absl::StrCat("cannot listen on '", o.listen, "': ", ListenFailure(o.listen)));
  }
  if (!o.metrics_listen.empty()) {
    absl::StatusOr<std::unique_ptr<prometheus::Exposer>> exposer = StartExposer(o.metrics_listen);
    if (!exposer.ok()) {
      p.server->Shutdown();
      return exposer.status();
    }
    p.exposer = *std::move(exposer);
    p.exposer->RegisterCollectable(p.metrics->registry());
    p.exposer->RegisterCollectable(p.metrics->scrape_time());
    p.metrics_port = p.exposer->GetListeningPorts().front();
  }
  p.server->GetHealthCheckService()->SetServingStatus(true);
  self->cache_ = p.cache.get();
  self->service_ = p.service.get();
  Log(LogLevel::kInfo, "serving",
      {{"port", self->port_},
       {"metrics_port", self->metrics_port()},
       {"model", o.model},
       {"weights_sha256", weights_sha},
       {"threads", p.pool->threads()},
       {"prepare_threads", o.prepare.threads},
       {"drain_delay_seconds", static_cast<double>(o.drain_delay.count()) / 1000},
       {"simd", simd::ActiveKernels().isa},
       {"tls", !o.tls_cert.empty()},
       {"mtls", !o.tls_client_ca.empty()},
       {"auth", !o.service.auth_token.empty()},
       {"replica", o.service.replica},
       {"version", kVersion}});
  return self;
}

void RiglessServer::Shutdown(std::chrono::milliseconds drain_delay,
                             std::chrono::milliseconds grace) {
  Parts& p = *parts_;
  absl::MutexLock lock(&p.shutdown_mutex);
  if (p.shut_down || p.server == nullptr) return;
  p.shut_down = true;
  // NOT_SERVING first, while calls are still accepted: a proxy's health check takes this
  // replica out of its rotation during the delay, so no new call is refused here because
  // the proxy did not know yet (and hashing would send its retries here again).
  p.server->GetHealthCheckService()->SetServingStatus(false);
  Log(LogLevel::kInfo, "draining",
      {{"streams_in_flight", p.service->streams_in_flight()},
       {"calls_in_flight", p.service->calls_in_flight()},
       {"drain_delay_seconds", static_cast<double>(drain_delay.count()) / 1000},
       {"grace_seconds", static_cast<double>(grace.count()) / 1000}});
  if (drain_delay.count() > 0) {
    absl::MutexLock delay(&p.delay_mutex);
    p.delay_mutex.AwaitWithTimeout(absl::Condition(&p.end_delay), absl::FromChrono(drain_delay));
  }
  p.service->StartDraining();
  Log(LogLevel::kInfo, "refusing_new_calls",
      {{"streams_in_flight", p.service->streams_in_flight()},
       {"calls_in_flight", p.service->calls_in_flight()}});
  // Wait for our own calls only: health Watch streams stay open forever and would
  // otherwise hold every drain for the whole grace period.
  const auto deadline = std::chrono::steady_clock::now() + grace;
  while (p.service->calls_in_flight() > 0 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const int cancelled = p.service->calls_in_flight();
  p.server->Shutdown(std::chrono::system_clock::now());  // cancels what is left
  p.server->Wait();
  if (cancelled > 0) Log(LogLevel::kWarning, "drain_timeout", {{"calls_cancelled", cancelled}});
  p.exposer.reset();
  Log(LogLevel::kInfo, "stopped", {});
}

void RiglessServer::EndDrainDelay() {
  Parts& p = *parts_;
  absl::MutexLock lock(&p.delay_mutex);
  p.end_delay = true;
}

void RiglessServer::Wait() {
  if (parts_->server != nullptr) parts_->server->Wait();
}

}  // namespace rigless::server
