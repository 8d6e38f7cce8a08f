// rigless::Client — the C++ client library of the rigless service.
//
//   rigless::ClientOptions options;
//   options.address = "localhost:50051";
//   auto client = rigless::Client::Create(options).value();
//   auto source = rigless::Client::EncodeMesh(source_rest, "walk.glb").value();
//   auto target = rigless::Client::EncodeMesh(target_rest, "knight.obj").value();
//   client->Stream(source, target, {frames.size(), [&](uint64_t i) { return frames[i]; }},
//                  {}, [&](uint64_t i, rigless::Vertices v) { ...; return absl::OkStatus(); });
//
// What it does for the caller: meshes are Draco-encoded and named by content (SHA-256),
// uploaded only when a replica lacks them; every call has a deadline; every call carries
// `x-rigless-target: <target mesh id>` so an L7 proxy can route a target's work to the
// replica that has it cached; NOT_FOUND (a replica without the mesh: restarted, evicted,
// or a different replica after failover) is answered by re-uploading and retrying;
// UNAVAILABLE (a replica draining or lost) and QUEUE_FULL are retried with jittered
// exponential backoff, never sooner than the server's retry hint; a stream that breaks is
// resumed on a new call from the first frame not yet answered, so the callback sees every
// frame exactly once, in order.
//
// Thread-safety: a Client may be used from several threads at once (one gRPC channel).
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "rigless/v1/rigless.pb.h"
#include "wire/wire.h"

namespace rigless {

struct ClientOptions {
  // host:port of a server or proxy. Required.
  std::string address;
  // Deadline of each unary call and upload. Default 60 s.
  std::chrono::milliseconds call_timeout{60'000};
  // Deadline of one StreamTransfer call (a resumed stream gets a new one). Default 1 h.
  std::chrono::milliseconds stream_timeout{3'600'000};
  // Attempts per operation (first try included) on retryable errors. Default 12: with the
  // backoff below the retries span 6.6-13 s, longer than a proxy takes to stop routing to
  // a replica that turned NOT_SERVING (HAProxy's consistent hashing sends every retry of a
  // call to the same replica until then; docs/deploy.md, "Draining").
  int max_attempts = 12;
  // First backoff between attempts, doubled each time up to max_backoff. Each wait is
  // drawn from [b/2, b] for backoff b ("equal jitter"), so that clients refused together do
  // not come back together; never shorter than the server's ErrorDetail.retry_after_ms.
  // Defaults 50 ms and 2 s.
  std::chrono::milliseconds backoff{50};
  std::chrono::milliseconds max_backoff{2'000};
  // Frames sent ahead of the last answer (flow control). Default 4.
  int window = 4;
  // Bits per coordinate of source frames on the wire. Default 16.
  int frame_bits = 16;
  // When > 0: source frames are quantised with a step instead of frame_bits, the one that
  // keeps their error within this fraction of the source rest's height (its Y extent),
  // e.g. 1e-4, sent as StreamHeader/TransferRequest.source_coding.step. Default 0:
  // frame_bits. At most 0.1.
  double source_max_error_of_height = 0;
  // The precision of the result frames is the request's: TransferOptions.output_coding, an
  // error bound (max_error_of_height) the server resolves to a step on the target's box
  // and reports; unset, the server's default bound 1e-4 of the target's height.
  // Upload chunk size. Default 256 KiB.
  size_t chunk_bytes = 256 << 10;
  // Open a connection of its own instead of sharing one with other Clients of the same
  // address and options (gRPC shares by default). Load generators set it so each worker
  // looks like a separate pipeline to the proxy. Default false.
  bool own_connection = false;
  // Bearer token sent as `authorization: Bearer <token>`; empty = none.
  std::string auth_token;
  // TLS: use it when true; PEM contents (not paths) of the CA that signed the server
  // certificate (empty: system roots) and, for mTLS, the client certificate and key.
  bool tls = false;
  std::string tls_root_ca;
  std::string tls_client_cert;
  std::string tls_client_key;
  // TLS only: check the server certificate against this name instead of the host part of
  // `address` (tests, proxies).
  std::string tls_server_name;
};

// A mesh as the service knows it: its Draco bytes and id. The mesh the server works on is
// the Draco-decoded one (`mesh`), which differs from the input by the quantisation step.
struct MeshRef {
  std::string id;     // hex SHA-256 of `draco`
  std::string draco;  // upload bytes
  std::string name;   // for messages ("knight.obj")
  Mesh mesh;          // decoded, as the server sees it (same vertex order as the input)
};

// Where the frames of a stream come from: `count` frames, produced on demand (a resumed
// stream asks for some again). Frame i is a posed source, N_source×3 in source units.
struct FrameSource {
  uint64_t count = 0;
  std::function<absl::StatusOr<Vertices>(uint64_t index)> frame;
};

// Called with each result frame, in order, exactly once: index and N_target×3 vertices.
using FrameCallback = std::function<absl::Status(uint64_t index, Vertices vertices)>;

// Called with each result frame of a transforms stream, in order, exactly once: the target's
// K part transforms, in its normalised frame about skin.centres (docs/service.md, "Transforms
// stream"); skin.Pose(transforms) is the target posed, as Stream would deliver it. `skin` is
// the one the server sent for this call (a resumed call sends it again).
using PartMotionCallback = std::function<absl::Status(uint64_t index, const wire::TargetSkin& skin,
                                                      PartTransforms transforms)>;

struct StreamStats {
  uint64_t frames = 0;                // answered frames delivered to the callback
  uint64_t resumes = 0;               // calls reopened after a failure
  uint64_t reuploads = 0;             // meshes uploaded again after NOT_FOUND
  uint64_t bytes_sent = 0;            // frame payload bytes, source side
  uint64_t bytes_received = 0;        // frame payload bytes, target side
  uint64_t skin_bytes = 0;            // a transforms stream's skin, once per call
  std::vector<std::string> replicas;  // replica of each call, in order
};

// Errors of Client methods that the server made keep its rigless.v1.ErrorDetail (reason,
// field, frame_index, limit, missing ids, retry hint) as a payload of the absl::Status, under
// the type URL of that message (wire::kErrorDetailTypeUrl); ErrorDetailOf reads it back.
// Errors the client made itself (bad options, encoding) and transport errors carry none.
std::optional<v1::ErrorDetail> ErrorDetailOf(const absl::Status& status);

class Client {
 public:
  // Errors: InvalidArgument for options out of range (names the field).
  static absl::StatusOr<std::unique_ptr<Client>> Create(const ClientOptions& options);
  ~Client();

  // Encodes a rest mesh for upload (no RPC). Errors: those of EncodeDraco/DecodeDraco.
  static absl::StatusOr<MeshRef> EncodeMesh(const Mesh& rest, const std::string& name,
                                            int draco_bits = 14);

  // Uploads those of `meshes` the replica behind `affinity_id` lacks. Returns how many
  // were uploaded.
  absl::StatusOr<int> EnsureMeshes(const std::vector<const MeshRef*>& meshes,
                                   const std::string& affinity_id);

  // One pose: `posed` is N_source×3 in the source's vertex order. Returns N_target×3.
  absl::StatusOr<Vertices> Transfer(const MeshRef& source, const Vertices& posed,
                                    const MeshRef& target, const v1::TransferOptions& options = {});

  // An animation: calls on_frame(index, vertices) for every frame in order, exactly once
  // each, resuming across failures. Stops at the first error of on_frame or the source.
  // With options.output FRAME_OUTPUT_PART_TRANSFORMS the server sends the target's skin once
  // per call and K part transforms per frame, and the vertices are posed here with the
  // server's LBS kernel: within the same error bound as the vertex stream, at a per-frame
  // cost on the wire that does not grow with the target's vertex count.
  absl::Status Stream(const MeshRef& source, const MeshRef& target, const FrameSource& frames,
                      const v1::TransferOptions& options, const FrameCallback& on_frame,
                      StreamStats* stats = nullptr);

  // A transforms stream (options.output is set to FRAME_OUTPUT_PART_TRANSFORMS) that hands
  // over the part motion instead of posing the target: for a caller that plays the transforms
  // itself (an engine's skeleton, a skinned file), whose cost per frame on both sides then
  // does not depend on the target's vertex count. Delivery, resumption and errors as Stream.
  absl::Status StreamPartMotion(const MeshRef& source, const MeshRef& target,
                                const FrameSource& frames, v1::TransferOptions options,
                                const PartMotionCallback& on_motion, StreamStats* stats = nullptr);

  absl::StatusOr<v1::ModelInfo> ModelInfo();
  // grpc.health.v1 status of the whole server: "SERVING", "NOT_SERVING", ... Errors: the
  // call's (UNAVAILABLE when nothing listens or the server is draining).
  absl::StatusOr<std::string> Health(std::chrono::milliseconds timeout);
  absl::StatusOr<v1::GetSkinningResponse> Skinning(const MeshRef& mesh);

 private:
  struct Impl;
  class Retrier;
  // Where a stream's results go: vertices (Stream), or part motion (StreamPartMotion).
  struct ResultSink {
    const FrameCallback* vertices = nullptr;
    const PartMotionCallback* motion = nullptr;
  };
  absl::Status StreamResults(const MeshRef& source, const MeshRef& target,
                             const FrameSource& frames, const v1::TransferOptions& options,
                             const ResultSink& sink, StreamStats* stats);
  explicit Client(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace rigless
