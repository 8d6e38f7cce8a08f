// A complete rigless server in one object: model, cache, worker pool, preparation queue,
// the Retarget service, gRPC health and reflection, optional TLS/mTLS, and the Prometheus
// endpoint.
// Used by rigless-server, `rigless serve`, `rigless retarget` without --server (an
// in-process server) and the tests.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/geometry/validate.h"
#include "server/mesh_cache.h"
#include "server/prepare_queue.h"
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
  // Mesh preparation (uploads, rebuilds of evicted meshes): its own threads, queue and
  // deadline, apart from the worker threads (server/prepare_queue.h). Defaults 1, 16, 120 s.
  PrepareQueueOptions prepare;
  MeshCacheOptions cache;
  MeshLimits mesh_limits;
  ServiceOptions service;
  // SIGTERM: health turns NOT_SERVING at once, but new calls are still accepted for
  // drain_delay, so that a proxy's health checks see NOT_SERVING and route new calls
  // elsewhere before this replica refuses any (HAProxy: fall 2 × (inter 1 s + timeout
  // check 1 s) = 4 s at worst in deploy/haproxy/haproxy.cfg; the default adds 2 s). Then
  // new calls are refused (SHUTTING_DOWN) and the calls in flight get `grace` to finish
  // before they are cancelled. Defaults 6 s and 30 s (keep Kubernetes'
  // terminationGracePeriodSeconds above preStop + drain_delay + grace).
  std::chrono::milliseconds drain_delay{6'000};
  std::chrono::milliseconds grace{30'000};
  // Connections older than this get a GOAWAY (no new calls on them; clients reconnect, so
  // direct clients rebalance after a scale-out); the calls running on them finish however
  // long they take (gRPC's max-connection-age grace is left unlimited: streams are the
  // product and may run for hours). 0 = never. Default 300 s.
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
  // Tests only: called on a preparation thread at the start of every preparation, with
  // the mesh id and the preparation's control; a test blocks in it (polling the control)
  // to hold the preparation threads busy with a small mesh. A non-OK status ends that
  // preparation with it. Unset in production.
  std::function<absl::Status(const std::string& mesh_id, const PrepareControl& control)>
      prepare_hook;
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

  // The drain: health NOT_SERVING; new calls still accepted for `drain_delay` (or until
  // EndDrainDelay); then new calls are refused, calls in flight get up to `grace`, what is
  // left is cancelled, and the server stops. Idempotent (a second call waits for the
  // first to finish); thread-safe.
  void Shutdown(std::chrono::milliseconds drain_delay, std::chrono::milliseconds grace);
  // Without a drain delay: what tests and an in-process server (no proxy in front) use.
  void Shutdown(std::chrono::milliseconds grace) { Shutdown(std::chrono::milliseconds(0), grace); }
  // The configured drain (SIGTERM).
  void Shutdown() { Shutdown(options_.drain_delay, options_.grace); }
  // Cuts a running drain delay short (a second SIGTERM/SIGINT): refusing starts now.
  void EndDrainDelay();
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
