// The rigless.v1.Retarget service on gRPC's callback API.
//
// Handlers only translate between proto and core (docs/architecture.md): wire decoding,
// validation of request fields, cache lookups, then core's Retargeter on a worker thread,
// then wire encoding. Frames of one stream run one at a time and in order (the handler
// reads the next frame only after the previous answer was written, which is also the
// stream's backpressure); different streams run in parallel on the WorkerPool. Meshes are
// prepared (uploads, and rebuilds of evicted meshes from their cached upload) on the
// PrepareQueue's own threads, never on the frame workers nor on gRPC's threads. A full
// pool or preparation queue answers RESOURCE_EXHAUSTED (QUEUE_FULL, with a retry hint); a
// missing mesh NOT_FOUND naming it; every bad input INVALID_ARGUMENT naming the field,
// frame or vertex — and the server keeps serving. Every refusal and failure is logged at
// warning with its reason, code, mesh and client.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "core/retarget/retargeter.h"
#include "rigless/v1/rigless.grpc.pb.h"
#include "server/call_watchdog.h"
#include "server/mesh_cache.h"
#include "server/prepare_queue.h"
#include "server/service_metrics.h"
#include "server/worker_pool.h"

namespace rigless::server {

struct ServiceOptions {
  // Largest upload (Draco bytes). Default 64 MiB.
  uint64_t max_upload_bytes = uint64_t{64} << 20;
  // Most frames one StreamTransfer may carry. Default 1,000,000 (9 h at 30 fps).
  uint64_t max_frames_per_stream = 1'000'000;
  // Most StreamTransfer calls open at once on this replica. Default 64.
  int max_concurrent_streams = 64;
  // Most ids in one HasMeshes request. Default 64.
  int max_ids_per_request = 64;
  // Most refinement iterations a request may ask for. Default 50.
  int max_refine_iterations = 50;
  // Bearer token clients must send as "authorization: Bearer <token>"; empty = no auth.
  std::string auth_token;
  // This replica's name in responses and logs (default: the host name).
  std::string replica;
  // Deadlines on the client (0 = none); a call past one is cancelled, freeing its slot and
  // pins. The first message (stream or upload header) must arrive within
  // first_message_timeout (default 10 s); after it, every further message, and every
  // answer the client has to drain, within idle_timeout (default 60 s); a whole upload
  // within upload_timeout (default 300 s: 64 MiB at 0.2 MiB/s).
  std::chrono::milliseconds first_message_timeout{10'000};
  std::chrono::milliseconds idle_timeout{60'000};
  std::chrono::milliseconds upload_timeout{300'000};
};

class RetargetService final : public v1::Retarget::CallbackService {
 public:
  // Everything is borrowed and must outlive the service (RiglessServer owns them).
  RetargetService(const Retargeter* retargeter, MeshCache* cache, WorkerPool* pool,
                  PrepareQueue* prepare, ServiceMetrics* metrics, ServiceOptions options,
                  v1::ModelInfo model_info);

  grpc::ServerUnaryReactor* HasMeshes(grpc::CallbackServerContext* context,
                                      const v1::HasMeshesRequest* request,
                                      v1::HasMeshesResponse* response) override;
  grpc::ServerReadReactor<v1::UploadMeshRequest>* UploadMesh(
      grpc::CallbackServerContext* context, v1::UploadMeshResponse* response) override;
  grpc::ServerUnaryReactor* Transfer(grpc::CallbackServerContext* context,
                                     const v1::TransferRequest* request,
                                     v1::TransferResponse* response) override;
  grpc::ServerBidiReactor<v1::StreamTransferRequest, v1::StreamTransferResponse>* StreamTransfer(
      grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* GetSkinning(grpc::CallbackServerContext* context,
                                        const v1::GetSkinningRequest* request,
                                        v1::GetSkinningResponse* response) override;
  grpc::ServerUnaryReactor* GetModelInfo(grpc::CallbackServerContext* context,
                                         const v1::GetModelInfoRequest* request,
                                         v1::ModelInfo* response) override;

  int streams_in_flight() const { return streams_.load(); }
  // Calls of this service being served (not counting health checks).
  int calls_in_flight() const { return calls_.load(); }
  // From now on new calls get UNAVAILABLE (reason SHUTTING_DOWN; clients retry on another
  // replica) while calls in flight continue. Used by RiglessServer::Shutdown once its drain
  // delay is over.
  void StartDraining() { draining_.store(true); }

  // Internals shared with the reactors in service.cc.
  const Retargeter& retargeter() const { return *retargeter_; }
  MeshCache& cache() { return *cache_; }
  WorkerPool& pool() { return *pool_; }
  PrepareQueue& prepare() { return *prepare_; }
  ServiceMetrics& metrics() { return *metrics_; }
  const ServiceOptions& options() const { return options_; }
  // Whether a new call may start: not draining, and the bearer token if one is configured.
  grpc::Status Admit(const grpc::CallbackServerContext* context) const;
  void CallStarted() { calls_.fetch_add(1); }
  void CallFinished() { calls_.fetch_sub(1); }
  bool TryOpenStream();
  void CloseStream();
  // Enforces the client deadlines of ServiceOptions (see CallWatchdog).
  CallWatchdog& watchdog() { return watchdog_; }

 private:
  const Retargeter* retargeter_;
  MeshCache* cache_;
  WorkerPool* pool_;
  PrepareQueue* prepare_;
  ServiceMetrics* metrics_;
  ServiceOptions options_;
  v1::ModelInfo model_info_;
  std::atomic<int> streams_{0};
  std::atomic<int> calls_{0};
  std::atomic<bool> draining_{false};
  CallWatchdog watchdog_;
};

}  // namespace rigless::server
