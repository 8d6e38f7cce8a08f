// Serves a Registry over HTTP for Prometheus to scrape, on its own port and thread.
//
//   Registry registry;
//   ...
//   absl::StatusOr<std::unique_ptr<Exposer>> exposer = Exposer::Start("0.0.0.0:9090", registry);
//   if (!exposer.ok()) return exposer.status();
//   int port = (*exposer)->port();  // the bound port
//   ...
//   exposer->reset();  // stops serving
//
// Routes (HTTP/1.0 and 1.1, GET or HEAD; every answer carries Content-Length and
// "Connection: close", and the connection is closed after it):
//   /metrics  200, Content-Type "text/plain; version=0.0.4; charset=utf-8", Registry::Serialize()
//   /healthz  200, "text/plain; charset=utf-8", body "ok" (the process is up; readiness is
//             the gRPC health service's job)
//   other     404; a known path with another method 405 (Allow: GET, HEAD); a malformed
//             request line 400; an HTTP version other than 1.0/1.1 505; a request head (request
//             line and headers) over ExposerOptions::max_request_bytes 431.
// A query string is ignored ("/metrics?x=1" is /metrics); a request body is ignored.
//
// One thread multiplexes every connection with poll(), so a client that connects and
// sends nothing, or reads its answer slowly, never delays other scrapes: each connection
// has a deadline (read_timeout to deliver its request, write_timeout to take its answer)
// after which it is closed without an answer.
#pragma once

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "server/metrics/registry.h"

namespace rigless::metrics {

struct ExposerOptions {
  // Longest a client may take from connecting to the end of its request head; then the
  // connection is closed unanswered. Default 5 s. Must be > 0.
  std::chrono::milliseconds read_timeout{5000};
  // Longest a client may take to receive the whole answer. Default 10 s. Must be > 0.
  std::chrono::milliseconds write_timeout{10000};
  // Largest request head, in bytes; a longer one is answered 431. Default 8 KiB. >= 64.
  size_t max_request_bytes = 8 * 1024;
  // Connections served at once; further ones wait in the kernel's accept backlog.
  // Default 32. Must be >= 1.
  int max_connections = 32;
};

// A running HTTP endpoint. Created by Start; the destructor stops it.
//
// Thread-safety: port() may be called from any thread. The serving thread calls
// Registry::Serialize (and so the registry's collect callbacks) once per /metrics request.
class Exposer {
 public:
  // Binds `bind_address`, "host:port" with an IPv4 host ("0.0.0.0" for every interface,
  // "127.0.0.1" or "localhost" for loopback only) and a decimal port, 0 for one the kernel
  // picks (see port()), and starts serving `registry`, which must outlive the Exposer.
  // Errors: INVALID_ARGUMENT for a malformed address ("metrics address 'x' is not
  // host:port ...") or options; the errno-derived status of socket(), bind() or listen()
  // otherwise (e.g. "cannot bind metrics address '0.0.0.0:9090': Address already in use").
  static absl::StatusOr<std::unique_ptr<Exposer>> Start(const std::string& bind_address,
                                                        const Registry& registry,
                                                        const ExposerOptions& options = {});

  Exposer(const Exposer&) = delete;
  Exposer& operator=(const Exposer&) = delete;
  // Stops accepting, closes every open connection (answers in flight are cut off) and
  // joins the serving thread. Returns promptly: the thread never blocks outside poll().
  ~Exposer();

  // The bound TCP port (the kernel's choice when Start was given port 0).
  int port() const { return port_; }

 private:
  Exposer(int listen_fd, int wake_read_fd, int wake_write_fd, int port, const Registry& registry,
          const ExposerOptions& options);

  void Serve();  // the serving thread's loop; returns when woken through wake_write_fd_

  const int listen_fd_;
  const int wake_read_fd_;  // readable once the destructor asks the thread to stop
  const int wake_write_fd_;
  const int port_;
  const Registry& registry_;
  const ExposerOptions options_;
  std::thread thread_;
};

}  // namespace rigless::metrics
