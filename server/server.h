// A complete rigless server in one object: model, cache, worker pool, the Retarget
// service, gRPC health and reflection, optional TLS/mTLS, and the Prometheus endpoint.
// Used by rigless-server, `rigless serve`, `rigless retarget` without --server (an
// in-process server) and the tests.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/io/validate.h"
#include "server/mesh_cache.h"
#include "server/service.h"

namespace rigless::server {

struct ServerOptions {
  // gRPC listen address, host:port (port 0 picks a free one). Default 0.0.0.0:50051.
  std::string listen = "0.0.0.0:50051";
  // Prometheus endpoint (GET /metrics), its own port; "" turns it off. Default 0.0.0.0:9090.
  std::string metrics_listen = "0.0.0.0:9090";
  // Weights file (safetensors). Default: the shipped default model.
  std::string model = "models/default/model.safetensors";
  // Worker threads (0 = one per CPU core) and queued tasks beyond them. Defaults 0 and 64.
  int threads = 0;
  int queue_capacity = 64;
  MeshCacheOptions cache;
  MeshLimits mesh_limits;
  ServiceOptions service;
  // SIGTERM: streams in flight may finish for this long before they are cancelled.
  // Default 30 s (keep Kubernetes' terminationGracePeriodSeconds above it).
  std::chrono::milliseconds grace{30'000};
  // Connections are closed (gracefully) after this age so clients rebalance across
  // replicas after a scale-out; 0 = never. Default 300 s.
  std::chrono::milliseconds max_connection_age{300'000};
  // HTTP/2 keepalive: the server pings a connection after this long without traffic and
  // closes it when no answer came within keepalive_timeout (a client that vanished without
  // closing its socket). 0 = no pings. Defaults 60 s and 20 s.
  std::chrono::milliseconds keepalive_time{60'000};
  std::chrono::milliseconds keepalive_timeout{20'000};
  // Largest gRPC message received or sent. Default 64 MiB (a float32 frame of a
  // 2M-vertex mesh is 24 MB; uploads come in chunks of at most 1 MiB).
  size_t max_message_bytes = size_t{64} << 20;
  // TLS: PEM files of the server certificate chain and key; both or neither. With
  // tls_client_ca the server requires and verifies client certificates (mTLS).
  std::string tls_cert;
  std::string tls_key;
  std::string tls_client_ca;
};

class RiglessServer {
 public:
  // Loads and validates the model, then starts serving; health is SERVING only after
  // that. Errors: the model's (missing, corrupt, incompatible file: nothing listens
  // then), an unreadable TLS file, an address that cannot be bound.
  static absl::StatusOr<std::unique_ptr<RiglessServer>> Start(const ServerOptions& options);
  ~RiglessServer();  // Shutdown with the configured grace if still running

  int port() const { return port_; }
  int metrics_port() const;  // 0 when metrics are off
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  MeshCache& cache() { return *cache_; }
  RetargetService& service() { return *service_; }
  const RetargetService& service() const { return *service_; }

  // Health NOT_SERVING, then waits up to `grace` for calls in flight (new calls are
  // refused), cancels what is left, and stops. Idempotent; thread-safe.
  void Shutdown(std::chrono::milliseconds grace);
  void Shutdown() { Shutdown(options_.grace); }
  // Blocks until Shutdown completed.
  void Wait();

 private:
  struct Parts;
  explicit RiglessServer(ServerOptions options);
  ServerOptions options_;
  std::unique_ptr<Parts> parts_;
  MeshCache* cache_ = nullptr;
  RetargetService* service_ = nullptr;
  int port_ = 0;
};

}  // namespace rigless::server
