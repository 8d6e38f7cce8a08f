// The service's Prometheus metrics (names per docs/ARCHITECTURE.md: `rigless_` prefix,
// seconds, `_total` counters, no mesh ids in labels), and the process's own in the
// standard `process_*` names of the Prometheus client libraries (resident memory, CPU
// seconds, open file descriptors, start time; read from /proc at scrape time). Handlers
// call the methods below; they only touch atomics, so they are cheap on the frame path.
// Thread-safe.
#pragma once

#include <grpcpp/support/status.h>

#include <string>
#include <string_view>

#include "server/mesh_cache.h"
#include "server/metrics/registry.h"
#include "server/prepare_queue.h"
#include "server/worker_pool.h"

namespace rigless::server {

struct ModelLabels {
  std::string version;         // rigless version
  std::string weights_sha256;  // of the weights file
  std::string weights_format;  // its format version
};

class ServiceMetrics {
 public:
  // Registers every family in `registry`; `cache`, `pool` and `prepare` are read at scrape
  // time and must outlive the registry's use.
  ServiceMetrics(metrics::Registry* registry, const ModelLabels& model, const MeshCache* cache,
                 const WorkerPool* pool, const PrepareQueue* prepare);

  // A finished call: its method, status and seconds from its start to its end (for a
  // stream, the whole stream).
  void Request(std::string_view method, grpc::StatusCode code, double seconds);
  // A finished mesh preparation (PrepareQueue::Observer).
  void Prepare(PrepareResult result, double queue_seconds, double build_seconds);
  void Frame() { frames_->Increment(); }
  // A HasMeshes lookup of one id: whether this replica had it (the affinity signal).
  void Lookup(bool present) { (present ? lookups_present_ : lookups_missing_)->Increment(); }
  // stage: decode, prepare, encoder, kabsch, decoder, refine, lbs, codec.
  void Stage(std::string_view stage, double seconds);
  void Queue(double seconds) { queue_->Observe(seconds); }
  void StreamsInFlight(double delta) { streams_->Increment(delta); }
  void FramesInFlight(double delta) { frames_in_flight_->Increment(delta); }
  void Received(size_t bytes) { received_->Increment(static_cast<double>(bytes)); }
  void Sent(size_t bytes) { sent_->Increment(static_cast<double>(bytes)); }

 private:
  metrics::Family<metrics::Counter>* requests_;
  metrics::Family<metrics::Histogram>* request_seconds_;
  metrics::Histogram* prepare_seconds_;
  metrics::Histogram* prepare_queue_seconds_;
  metrics::Family<metrics::Histogram>* stages_;
  metrics::Counter* frames_;
  metrics::Counter* lookups_present_;
  metrics::Counter* lookups_missing_;
  metrics::Histogram* queue_;
  metrics::Gauge* streams_;
  metrics::Gauge* frames_in_flight_;
  metrics::Counter* received_;
  metrics::Counter* sent_;
};

// gRPC's canonical name of a status code ("OK", "NOT_FOUND", ...), the `code` label.
std::string_view StatusCodeName(grpc::StatusCode code);

}  // namespace rigless::server
