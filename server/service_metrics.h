// The service's Prometheus metrics, on prometheus-cpp (names per docs/service.md:
// `rigless_` prefix, seconds, `_total` counters, no mesh ids in labels), and the process's
// own in the standard `process_*` names of the Prometheus client libraries (resident
// memory, CPU seconds, open file descriptors, start time).
//
// Two collectables, both registered with the exposer (server/server.cc):
//   registry()     counters, gauges and histograms that handlers update: lock-free atomics
//                  (label children are looked up once, or under prometheus-cpp's family
//                  mutex for the per-method ones), cheap on the frame path;
//   scrape_time()  values that live elsewhere (cache, worker pool, preparation queue,
//                  /proc), read when Prometheus scrapes, so nothing has to push them.
// Thread-safe.
#pragma once

#include <grpcpp/support/status.h>
#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <memory>
#include <string>
#include <string_view>

#include "server/mesh_cache.h"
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
  // Registers every family; `cache`, `pool` and `prepare` are read at scrape time and must
  // outlive every scrape (the exposer is stopped before they are destroyed).
  ServiceMetrics(const ModelLabels& model, const MeshCache* cache, const WorkerPool* pool,
                 const PrepareQueue* prepare);
  ~ServiceMetrics();

  // What an exposer serves (prometheus::Exposer::RegisterCollectable takes weak pointers;
  // these stay valid for the ServiceMetrics' lifetime).
  std::shared_ptr<prometheus::Registry> registry() const { return registry_; }
  std::shared_ptr<prometheus::Collectable> scrape_time() const;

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
  class ScrapeTime;

  std::shared_ptr<prometheus::Registry> registry_;
  std::shared_ptr<ScrapeTime> scrape_time_;
  prometheus::Family<prometheus::Counter>* requests_;
  prometheus::Family<prometheus::Histogram>* request_seconds_;
  prometheus::Family<prometheus::Histogram>* stages_;
  prometheus::Histogram::BucketBoundaries request_buckets_;
  prometheus::Histogram::BucketBoundaries long_buckets_;
  prometheus::Histogram* prepare_seconds_;
  prometheus::Histogram* prepare_queue_seconds_;
  prometheus::Counter* frames_;
  prometheus::Counter* lookups_present_;
  prometheus::Counter* lookups_missing_;
  prometheus::Histogram* queue_;
  prometheus::Gauge* streams_;
  prometheus::Gauge* frames_in_flight_;
  prometheus::Counter* received_;
  prometheus::Counter* sent_;
};

// gRPC's canonical name of a status code ("OK", "NOT_FOUND", ...), the `code` label.
std::string_view StatusCodeName(grpc::StatusCode code);

}  // namespace rigless::server
