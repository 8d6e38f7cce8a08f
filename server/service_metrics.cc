#include "server/service_metrics.h"

namespace rigless::server {

ServiceMetrics::ServiceMetrics(metrics::Registry* registry, const ModelLabels& model,
                               const MeshCache* cache, const WorkerPool* pool) {
  requests_ =
      &registry->AddCounter("rigless_requests_total",
                            "RPCs finished, by method and gRPC status code.", {"method", "code"});
  stages_ = &registry->AddHistogram(
      "rigless_stage_seconds",
      "Server time per stage: decode (a frame from the wire, or an upload from Draco), prepare "
      "(proxy, skinning and part codes of a new mesh), encoder, kabsch, decoder, refine, lbs "
      "(per frame), codec (encoding the result).",
      {"stage"}, metrics::DefaultLatencyBuckets());
  frames_ = &registry->AddCounter("rigless_frames_total", "Frames transferred.", {}).WithLabels({});
  metrics::Family<metrics::Counter>& lookups = registry->AddCounter(
      "rigless_mesh_lookups_total",
      "Mesh ids asked about by HasMeshes, by whether this replica had them (present/missing): "
      "with affinity routing, missing ids are first sightings.",
      {"result"});
  lookups_present_ = &lookups.WithLabels({"present"});
  lookups_missing_ = &lookups.WithLabels({"missing"});
  queue_ = &registry
                ->AddHistogram("rigless_queue_seconds", "Time work waited for a worker thread.", {},
                               metrics::DefaultLatencyBuckets())
                .WithLabels({});
  streams_ = &registry->AddGauge("rigless_streams_in_flight", "Open StreamTransfer calls.", {})
                  .WithLabels({});
  frames_in_flight_ =
      &registry
           ->AddGauge("rigless_frames_in_flight",
                      "Frames queued or being computed (the autoscaling signal).", {})
           .WithLabels({});
  received_ = &registry
                   ->AddCounter("rigless_received_bytes_total",
                                "Protobuf bytes of request messages received.", {})
                   .WithLabels({});
  sent_ =
      &registry
           ->AddCounter("rigless_sent_bytes_total", "Protobuf bytes of response messages sent.", {})
           .WithLabels({});
  registry
      ->AddGauge("rigless_model_info", "The model this replica serves (value is always 1).",
                 {"version", "weights_sha256", "weights_format"})
      .WithLabels({model.version, model.weights_sha256, model.weights_format})
      .Set(1);

  registry->AddCallbackCounter(
      "rigless_cache_hits_total", "Prepared-mesh lookups answered from the cache.", {}, [cache] {
        return std::vector<metrics::CallbackSample>{{{}, static_cast<double>(cache->stats().hits)}};
      });
  registry->AddCallbackCounter(
      "rigless_cache_misses_total",
      "Prepared-mesh lookups that had to rebuild from the cached upload or found nothing.", {},
      [cache] {
        return std::vector<metrics::CallbackSample>{
            {{}, static_cast<double>(cache->stats().misses)}};
      });
  registry->AddCallbackCounter("rigless_cache_evictions_total",
                               "Cache entries (uploads or prepared meshes) evicted for the budget.",
                               {}, [cache] {
                                 return std::vector<metrics::CallbackSample>{
                                     {{}, static_cast<double>(cache->stats().evictions)}};
                               });
  registry->AddCallbackCounter("rigless_cache_builds_total", "Meshes prepared.", {}, [cache] {
    return std::vector<metrics::CallbackSample>{{{}, static_cast<double>(cache->stats().builds)}};
  });
  registry->AddCallbackGauge("rigless_cache_bytes",
                             "Bytes held by the mesh cache, by kind (upload, prepared).", {"kind"},
                             [cache] {
                               const MeshCacheStats s = cache->stats();
                               return std::vector<metrics::CallbackSample>{
                                   {{"upload"}, static_cast<double>(s.upload_bytes)},
                                   {{"prepared"}, static_cast<double>(s.prepared_bytes)}};
                             });
  registry->AddCallbackGauge("rigless_cache_entries", "Prepared meshes cached, by state.",
                             {"state"}, [cache] {
                               const MeshCacheStats s = cache->stats();
                               return std::vector<metrics::CallbackSample>{
                                   {{"all"}, static_cast<double>(s.prepared_entries)},
                                   {{"pinned"}, static_cast<double>(s.pinned_entries)}};
                             });
  registry->AddCallbackGauge(
      "rigless_worker_queue_length", "Tasks waiting for a worker thread.", {}, [pool] {
        return std::vector<metrics::CallbackSample>{{{}, static_cast<double>(pool->queued())}};
      });
  registry->AddCallbackGauge("rigless_workers_busy", "Worker threads running a task.", {}, [pool] {
    return std::vector<metrics::CallbackSample>{{{}, static_cast<double>(pool->busy())}};
  });
}

void ServiceMetrics::Request(std::string_view method, grpc::StatusCode code) {
  requests_->WithLabels({std::string(method), std::string(StatusCodeName(code))}).Increment();
}

void ServiceMetrics::Stage(std::string_view stage, double seconds) {
  stages_->WithLabels({std::string(stage)}).Observe(seconds);
}

std::string_view StatusCodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return "OK";
    case grpc::StatusCode::CANCELLED:
      return "CANCELLED";
    case grpc::StatusCode::UNKNOWN:
      return "UNKNOWN";
    case grpc::StatusCode::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::StatusCode::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::StatusCode::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::StatusCode::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::StatusCode::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::StatusCode::ABORTED:
      return "ABORTED";
    case grpc::StatusCode::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::StatusCode::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::StatusCode::INTERNAL:
      return "INTERNAL";
    case grpc::StatusCode::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::StatusCode::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::StatusCode::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return "UNKNOWN";
  }
}

}  // namespace rigless::server
