#include "client/client.h"

#include <grpcpp/grpcpp.h>

#include <algorithm>
#include <optional>
#include <random>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "core/base/status_macros.h"
#include "core/codec/content_hash.h"
#include "core/codec/draco_codec.h"
#include "core/codec/frame_codec.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "rigless/v1/rigless.grpc.pb.h"
#include "wire/wire.h"

namespace rigless {
namespace {

using Clock = std::chrono::system_clock;

using wire::FromGrpcStatus;

// Errors the service made carry an ErrorDetail; those without one come from the transport
// or a proxy (a replica lost mid-call), and are worth another attempt. The decision reads
// the detail's fields, never the message text.
bool Retryable(const grpc::Status& status) {
  v1::ErrorDetail detail;
  const bool ours = wire::ErrorDetailOf(status, &detail);
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::ABORTED:
      return true;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      // QUEUE_FULL: busy now. LIMIT_EXCEEDED only with a retry hint (every stream slot
      // taken); without one the request itself is over a limit and would fail again.
      return !ours || detail.reason() == wire::kQueueFull ||
             (detail.reason() == wire::kLimitExceeded && detail.retry_after_ms() > 0);
    case grpc::StatusCode::NOT_FOUND:
      return ours && detail.reason() == wire::kMeshNotFound;
    case grpc::StatusCode::INTERNAL:
    case grpc::StatusCode::UNKNOWN:
    case grpc::StatusCode::CANCELLED:
      return !ours;
    default:
      return false;
  }
}

// The server's ErrorDetail.retry_after_ms (0: none).
std::chrono::milliseconds RetryHint(const grpc::Status& status) {
  v1::ErrorDetail detail;
  if (!wire::ErrorDetailOf(status, &detail)) return std::chrono::milliseconds(0);
  // A hint is capped: a server's estimate must not park a client for minutes.
  return std::chrono::milliseconds(std::min<uint64_t>(detail.retry_after_ms(), 30'000));
}

std::vector<std::string> MissingIds(const grpc::Status& status) {
  v1::ErrorDetail detail;
  std::vector<std::string> ids;
  if (status.error_code() == grpc::StatusCode::NOT_FOUND && wire::ErrorDetailOf(status, &detail)) {
    ids.assign(detail.missing_mesh_ids().begin(), detail.missing_mesh_ids().end());
  }
  return ids;
}

}  // namespace

std::optional<v1::ErrorDetail> ErrorDetailOf(const absl::Status& status) {
  return wire::ErrorDetailOf(status);
}

struct Client::Impl {
  ClientOptions options;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<v1::Retarget::Stub> stub;

  void Setup(grpc::ClientContext* context, std::chrono::milliseconds timeout,
             const std::string& affinity_id) const {
    context->set_deadline(Clock::now() + timeout);
    if (!affinity_id.empty()) context->AddMetadata("x-rigless-target", affinity_id);
    if (!options.auth_token.empty()) {
      context->AddMetadata("authorization", "Bearer " + options.auth_token);
    }
  }

  // Waits before retry `attempt` (0 = the first retry) after `status`.
  void Backoff(int attempt, const grpc::Status& status = grpc::Status::OK) const {
    const std::chrono::milliseconds nominal = std::min<std::chrono::milliseconds>(
        options.backoff * (1 << std::min(attempt, 16)), options.max_backoff);
    std::chrono::milliseconds wait = nominal / 2;
    if (const int64_t spread = nominal.count() - wait.count(); spread > 0) {
      absl::MutexLock lock(&random_mutex);
      wait += std::chrono::milliseconds(std::uniform_int_distribution<int64_t>(0, spread)(random));
    }
    std::this_thread::sleep_for(std::max(wait, RetryHint(status)));
  }

  mutable absl::Mutex random_mutex;
  mutable std::mt19937_64 random ABSL_GUARDED_BY(random_mutex) =
      std::mt19937_64(std::random_device{}());

  grpc::Status Upload(const MeshRef& mesh, const std::string& affinity_id) const {
    grpc::ClientContext context;
    Setup(&context, options.call_timeout, affinity_id);
    v1::UploadMeshResponse response;
    std::unique_ptr<grpc::ClientWriter<v1::UploadMeshRequest>> writer =
        stub->UploadMesh(&context, &response);
    v1::UploadMeshRequest request;
    v1::UploadHeader* header = request.mutable_header();
    header->set_mesh_id(mesh.id);
    header->set_total_bytes(mesh.draco.size());
    header->set_name(mesh.name);
    // A failed Write means the server already answered (e.g. it had the mesh): Finish says.
    if (writer->Write(request)) {
      for (size_t offset = 0; offset < mesh.draco.size(); offset += options.chunk_bytes) {
        v1::UploadMeshRequest chunk;
        chunk.set_chunk(mesh.draco.substr(offset, options.chunk_bytes));
        if (!writer->Write(chunk)) break;
      }
      writer->WritesDone();
    }
    return writer->Finish();
  }

  // HasMeshes + uploads of the missing ones; one attempt.
  grpc::Status Ensure(const std::vector<const MeshRef*>& meshes, const std::string& affinity_id,
                      int* uploaded) const {
    grpc::ClientContext context;
    Setup(&context, options.call_timeout, affinity_id);
    v1::HasMeshesRequest request;
    for (const MeshRef* m : meshes) request.add_mesh_ids(m->id);
    v1::HasMeshesResponse response;
    grpc::Status status = stub->HasMeshes(&context, request, &response);
    if (!status.ok()) return status;
    for (const std::string& id : response.missing_mesh_ids()) {
      for (const MeshRef* m : meshes) {
        if (m->id != id) continue;
        status = Upload(*m, affinity_id);
        if (!status.ok()) return status;
        ++*uploaded;
        break;
      }
    }
    return grpc::Status::OK;
  }

  absl::Status StreamCall(const MeshRef& source, const MeshRef& target,
                          const QuantizationBox& source_box, const FrameCodecOptions& source_coding,
                          const FrameSource& frames, const v1::TransferOptions& transfer_options,
                          const ResultSink& sink, uint64_t* next, StreamStats& st,
                          grpc::Status* call_status) const;

  // Uploads the meshes a NOT_FOUND named (all of `meshes` if it named none).
  grpc::Status Reupload(const grpc::Status& not_found, const std::vector<const MeshRef*>& meshes,
                        const std::string& affinity_id, uint64_t* count) const {
    const std::vector<std::string> missing = MissingIds(not_found);
    for (const MeshRef* m : meshes) {
      if (!missing.empty() && std::find(missing.begin(), missing.end(), m->id) == missing.end()) {
        continue;
      }
      grpc::Status status = Upload(*m, affinity_id);
      if (!status.ok()) return status;
      if (count != nullptr) ++*count;
    }
    return grpc::Status::OK;
  }
};

// The client's one retry policy, shared by every call: after a failed attempt, whether to try
// again (Retryable: the status code and ErrorDetail.reason), having first re-uploaded the
// meshes a MESH_NOT_FOUND names and waited the backoff; at most ClientOptions::max_attempts
// failures in a row.
class Client::Retrier {
 public:
  Retrier(const Impl& impl, std::vector<const MeshRef*> meshes, std::string affinity_id,
          uint64_t* reuploads = nullptr)
      : impl_(impl),
        meshes_(std::move(meshes)),
        affinity_id_(std::move(affinity_id)),
        reuploads_(reuploads) {}

  // After a failure `*status`: true when the next attempt should run now; false when the
  // failure is final, `*status` then being the error to report (a failed re-upload's own).
  bool Again(grpc::Status* status) {
    ++failures_;
    if (!Retryable(*status) || failures_ >= impl_.options.max_attempts) return false;
    if (status->error_code() != grpc::StatusCode::NOT_FOUND) {
      impl_.Backoff(failures_ - 1, *status);
      return true;
    }
    if (grpc::Status up = impl_.Reupload(*status, meshes_, affinity_id_, reuploads_); !up.ok()) {
      *status = up;
      if (!Retryable(up)) return false;
    }
    // A first NOT_FOUND is routine (another replica took the call); repeated ones mean the
    // proxy is still routing to a replica that keeps losing the mesh: back off.
    if (++not_found_ > 1) impl_.Backoff(not_found_ - 2, *status);
    return true;
  }

  // Progress (a stream delivered a frame): the next failure starts a fresh count.
  void Progress() { failures_ = not_found_ = 0; }
  int failures() const { return failures_; }

 private:
  const Impl& impl_;
  const std::vector<const MeshRef*> meshes_;
  const std::string affinity_id_;
  uint64_t* const reuploads_;
  int failures_ = 0;
  int not_found_ = 0;
};

namespace {

// The coding of source frames: frame_bits, or the step of source_max_error_of_height.
absl::StatusOr<FrameCodecOptions> SourceCoding(const ClientOptions& options, const MeshRef& source,
                                               const QuantizationBox& box) {
  FrameCodecOptions coding;
  coding.bits = options.frame_bits;
  if (options.source_max_error_of_height > 0) {
    const double height = wire::MeshHeight(source.mesh.vertices);
    coding.step = StepForMaxError(options.source_max_error_of_height * height, box);
    if (!(coding.step > 0)) {
      return absl::InvalidArgumentError(absl::StrCat(
          source.name, ": ClientOptions.source_max_error_of_height ",
          options.source_max_error_of_height, " of a height of ", height, " leaves no step"));
    }
  }
  return coding;
}

}  // namespace

Client::Client(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Client::~Client() = default;

absl::StatusOr<std::unique_ptr<Client>> Client::Create(const ClientOptions& options) {
  if (options.address.empty()) return absl::InvalidArgumentError("ClientOptions.address is empty");
  if (options.max_attempts < 1) {
    return absl::InvalidArgumentError("ClientOptions.max_attempts must be at least 1");
  }
  if (options.window < 1) return absl::InvalidArgumentError("ClientOptions.window must be ≥ 1");
  if (options.backoff.count() < 0 || options.max_backoff < options.backoff) {
    return absl::InvalidArgumentError(
        "ClientOptions.backoff must be ≥ 0 and ClientOptions.max_backoff ≥ backoff");
  }
  if (options.chunk_bytes < 1024 || options.chunk_bytes > (size_t{1} << 20)) {
    return absl::InvalidArgumentError("ClientOptions.chunk_bytes must be in [1 KiB, 1 MiB]");
  }
  if (options.frame_bits < 8 || options.frame_bits > 24) {
    return absl::InvalidArgumentError("ClientOptions.frame_bits must be in 8..24");
  }
  if (!(options.source_max_error_of_height >= 0 && options.source_max_error_of_height <= 0.1)) {
    return absl::InvalidArgumentError(absl::StrCat("ClientOptions.source_max_error_of_height is ",
                                                   options.source_max_error_of_height,
                                                   "; it must be in [0, 0.1]"));
  }
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  args.SetMaxSendMessageSize(64 << 20);
  if (options.own_connection) args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  // Reconnect quickly after a lost connection (a replica or proxy restarted on the same
  // address): gRPC's default backoff (1 s, x1.6) and re-resolution limit kept a Client
  // failing fast for ~13 s after a proxy was back within 0.3 s, using up max_attempts
  // (tests/hardening/test_faults.py). Our own retry loop paces the calls.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  args.SetInt(GRPC_ARG_DNS_MIN_TIME_BETWEEN_RESOLUTIONS_MS, 200);
  if (options.tls) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options.tls_root_ca;
    ssl.pem_cert_chain = options.tls_client_cert;
    ssl.pem_private_key = options.tls_client_key;
    credentials = grpc::SslCredentials(ssl);
    if (!options.tls_server_name.empty()) {
      args.SetSslTargetNameOverride(options.tls_server_name);
    }
  }
  impl->channel = grpc::CreateCustomChannel(options.address, credentials, args);
  impl->stub = v1::Retarget::NewStub(impl->channel);
  return std::unique_ptr<Client>(new Client(std::move(impl)));
}

absl::StatusOr<MeshRef> Client::EncodeMesh(const Mesh& rest, const std::string& name,
                                           int draco_bits) {
  MeshRef ref;
  ref.name = name;
  DracoOptions draco;
  draco.position_quantization_bits = draco_bits;
  absl::StatusOr<std::string> bytes = EncodeDraco(rest, draco);
  if (!bytes.ok()) {
    return absl::Status(bytes.status().code(), absl::StrCat(name, ": ", bytes.status().message()));
  }
  ref.draco = *std::move(bytes);
  ref.id = Sha256Hex(ref.draco);
  RIGLESS_ASSIGN_OR_RETURN(ref.mesh, DecodeDraco(ref.draco));
  return ref;
}

absl::StatusOr<int> Client::EnsureMeshes(const std::vector<const MeshRef*>& meshes,
                                         const std::string& affinity_id) {
  // Counted over every attempt: an upload that went through before a later step failed was
  // still an upload.
  int uploaded = 0;
  Retrier retrier(*impl_, meshes, affinity_id);
  grpc::Status status;
  do {
    status = impl_->Ensure(meshes, affinity_id, &uploaded);
    if (status.ok()) return uploaded;
  } while (retrier.Again(&status));
  return FromGrpcStatus(status, "uploading meshes");
}

absl::StatusOr<Vertices> Client::Transfer(const MeshRef& source, const Vertices& posed,
                                          const MeshRef& target,
                                          const v1::TransferOptions& options) {
  const std::vector<const MeshRef*> meshes = {&source, &target};
  RIGLESS_ASSIGN_OR_RETURN(int uploaded, EnsureMeshes(meshes, target.id));
  (void)uploaded;
  const QuantizationBox source_box = BoxAround(source.mesh.vertices);
  RIGLESS_ASSIGN_OR_RETURN(FrameCodecOptions coding,
                           SourceCoding(impl_->options, source, source_box));
  coding.delta = false;
  RIGLESS_ASSIGN_OR_RETURN(FrameEncoder encoder, FrameEncoder::Create(source_box, coding));
  RIGLESS_ASSIGN_OR_RETURN(EncodedFrame frame, encoder.Encode(posed));

  v1::TransferRequest request;
  request.set_source_mesh_id(source.id);
  request.set_target_mesh_id(target.id);
  *request.mutable_options() = options;
  wire::FrameToProto(frame, request.mutable_source_positions());
  wire::BoxToProto(source_box, request.mutable_source_box());
  wire::CodingToProto(coding, request.mutable_source_coding());

  v1::TransferResponse response;
  Retrier retrier(*impl_, meshes, target.id);
  grpc::Status status;
  do {
    grpc::ClientContext context;
    impl_->Setup(&context, impl_->options.call_timeout, target.id);
    response.Clear();
    status = impl_->stub->Transfer(&context, request, &response);
  } while (!status.ok() && retrier.Again(&status));
  if (!status.ok()) return FromGrpcStatus(status, "Transfer");
  RIGLESS_ASSIGN_OR_RETURN(QuantizationBox box,
                           wire::BoxFromProto(response.target_box(), "target_box"));
  RIGLESS_ASSIGN_OR_RETURN(const FrameCodecOptions out_coding,
                           wire::CodingFromProto(response.target_coding(), "target_coding"));
  RIGLESS_ASSIGN_OR_RETURN(FrameDecoder decoder, FrameDecoder::Create(box, out_coding));
  RIGLESS_ASSIGN_OR_RETURN(EncodedFrame result, wire::FrameFromProto(response.target_positions()));
  return decoder.Decode(result);
}

namespace {

// What a started stream's results need, from its StreamStarted: the decoder of vertex frames,
// or for a transforms stream the target's skin, read from the skin_chunk responses that
// follow (with `response` as the buffer). False: the call broke while the skin came (its
// status says why; a retry may mend it). Errors: an answer this client cannot use.
absl::StatusOr<bool> StartedStream(
    const v1::StreamStarted& started, const v1::TransferOptions& options, const MeshRef& target,
    grpc::ClientReaderWriter<v1::StreamTransferRequest, v1::StreamTransferResponse>& call,
    v1::StreamTransferResponse* response, std::optional<FrameDecoder>* decoder,
    std::optional<wire::TargetSkin>* skin, StreamStats* stats) {
  if (options.output() != v1::FRAME_OUTPUT_PART_TRANSFORMS) {
    RIGLESS_ASSIGN_OR_RETURN(QuantizationBox box,
                             wire::BoxFromProto(started.target_box(), "started.target_box"));
    RIGLESS_ASSIGN_OR_RETURN(
        FrameCodecOptions coding,
        wire::CodingFromProto(started.target_coding(), "started.target_coding"));
    RIGLESS_ASSIGN_OR_RETURN(FrameDecoder d, FrameDecoder::Create(box, coding));
    decoder->emplace(std::move(d));
    return true;
  }
  const uint64_t size = started.skin_bytes();
  if (size == 0 || !started.has_transform_coding()) {
    return absl::InternalError(
        "the server started a part-transforms stream without a skin or a transform coding");
  }
  std::string bytes;
  while (bytes.size() < size) {
    if (!call.Read(response)) return false;
    if (!response->has_skin_chunk()) {
      return absl::InternalError(absl::StrCat("the server sent another message after ",
                                              bytes.size(), " of ", size,
                                              " bytes of the target's skin"));
    }
    bytes += response->skin_chunk();
  }
  v1::PartSkin proto;
  if (bytes.size() != size || !proto.ParseFromString(bytes)) {
    return absl::InternalError(absl::StrCat("the target's skin (", bytes.size(), " of ", size,
                                            " bytes) does not parse as a PartSkin"));
  }
  RIGLESS_ASSIGN_OR_RETURN(wire::TargetSkin s,
                           wire::SkinFromProto(proto, target.mesh.num_vertices()));
  skin->emplace(std::move(s));
  stats->skin_bytes += size;
  return true;
}

}  // namespace

// One StreamTransfer call from frame *next on: delivers frames to the sink, advancing *next
// past each, and sets *call_status to how the call ended. Returns an error only for what a
// retry cannot mend: the callback's or the frame source's error, or an answer this client
// cannot decode.
absl::Status Client::Impl::StreamCall(const MeshRef& source, const MeshRef& target,
                                      const QuantizationBox& source_box,
                                      const FrameCodecOptions& source_coding,
                                      const FrameSource& frames,
                                      const v1::TransferOptions& transfer_options,
                                      const ResultSink& sink, uint64_t* next, StreamStats& st,
                                      grpc::Status* call_status) const {
  grpc::ClientContext context;
  Setup(&context, options.stream_timeout, target.id);
  std::unique_ptr<grpc::ClientReaderWriter<v1::StreamTransferRequest, v1::StreamTransferResponse>>
      call = stub->StreamTransfer(&context);

  v1::StreamTransferRequest header_message;
  v1::StreamHeader* header = header_message.mutable_header();
  header->set_source_mesh_id(source.id);
  header->set_target_mesh_id(target.id);
  *header->mutable_options() = transfer_options;
  wire::BoxToProto(source_box, header->mutable_source_box());
  wire::CodingToProto(source_coding, header->mutable_source_coding());
  header->set_first_frame_index(*next);
  header->set_frame_count(frames.count - *next);
  call->Write(header_message);

  // How result frames become vertices: decoded positions, or (a transforms stream) part
  // transforms posed here with the target's skin. Set once the stream has started.
  v1::StreamTransferResponse response;
  std::optional<FrameDecoder> decoder;
  std::optional<wire::TargetSkin> skin;
  v1::PartTransformCoding transform_coding;
  bool started = false;
  if (call->Read(&response) && response.has_started()) {
    st.replicas.push_back(response.started().replica());
    transform_coding = response.started().transform_coding();
    absl::StatusOr<bool> usable = StartedStream(response.started(), transfer_options, target, *call,
                                                &response, &decoder, &skin, &st);
    if (!usable.ok()) {
      context.TryCancel();
      call->Finish();
      return usable.status();
    }
    started = *usable;
  }

  // What this thread and the writer share: the writer keeps up to `window` frames ahead of
  // the answers.
  struct Flow {
    absl::Mutex mutex;
    uint64_t acknowledged ABSL_GUARDED_BY(mutex) = 0;  // frames answered, so far
    uint64_t writing ABSL_GUARDED_BY(mutex) = 0;       // the frame the writer would send
    uint64_t window = 0;
    bool stop_writing ABSL_GUARDED_BY(mutex) = false;
    absl::Status source_error ABSL_GUARDED_BY(mutex);
    bool MayWrite() const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
      return stop_writing || writing < acknowledged + window;
    }
  } flow;
  {
    absl::MutexLock lock(&flow.mutex);
    flow.acknowledged = *next;
    flow.stop_writing = !started;
  }
  flow.window = static_cast<uint64_t>(options.window);
  const uint64_t first = *next;
  uint64_t bytes_sent = 0;  // the writer's until it is joined
  std::thread writer([&] {
    absl::StatusOr<FrameEncoder> encoder = FrameEncoder::Create(source_box, source_coding);
    if (!encoder.ok()) {
      absl::MutexLock lock(&flow.mutex);
      flow.source_error = encoder.status();
      flow.stop_writing = true;
    }
    for (uint64_t i = first; i < frames.count; ++i) {
      {
        absl::MutexLock lock(&flow.mutex);
        flow.writing = i;
        flow.mutex.Await(absl::Condition(&flow, &Flow::MayWrite));
        if (flow.stop_writing) break;
      }
      absl::StatusOr<Vertices> posed = frames.frame(i);
      absl::StatusOr<EncodedFrame> encoded =
          posed.ok() ? encoder->Encode(*posed) : absl::StatusOr<EncodedFrame>(posed.status());
      if (!encoded.ok()) {
        absl::MutexLock lock(&flow.mutex);
        flow.source_error =
            absl::Status(encoded.status().code(),
                         absl::StrCat("source frame ", i, ": ", encoded.status().message()));
        flow.stop_writing = true;
        context.TryCancel();
        break;
      }
      v1::StreamTransferRequest message;
      message.mutable_frame()->set_index(i);
      wire::FrameToProto(*encoded, message.mutable_frame()->mutable_positions());
      bytes_sent += encoded->bytes.size();
      if (!call->Write(message)) break;
    }
    call->WritesDone();
  });

  absl::Status callback_error;
  // A result frame handed to the sink (its part transforms, or the vertices, decoded or posed
  // here); counts its payload bytes. An error of decoding is prefixed with the frame.
  const auto deliver = [&](const v1::TargetFrame& frame) -> absl::Status {
    const auto bad_frame = [&](const absl::Status& status) {
      return absl::Status(status.code(),
                          absl::StrCat("result frame ", *next, ": ", status.message()));
    };
    if (skin.has_value()) {
      st.bytes_received += frame.part_transforms().ByteSizeLong();
      absl::StatusOr<PartTransforms> transforms = wire::PartTransformsFromProto(
          frame.part_transforms(), transform_coding, skin->weights.num_parts);
      if (!transforms.ok()) return bad_frame(transforms.status());
      if (sink.motion != nullptr) return (*sink.motion)(*next, *skin, *std::move(transforms));
      absl::StatusOr<Vertices> posed = skin->Pose(*transforms);
      if (!posed.ok()) return bad_frame(posed.status());
      return (*sink.vertices)(*next, *std::move(posed));
    }
    absl::StatusOr<EncodedFrame> encoded = wire::FrameFromProto(frame.positions());
    if (!encoded.ok()) return bad_frame(encoded.status());
    st.bytes_received += encoded->bytes.size();
    absl::StatusOr<Vertices> decoded = decoder->Decode(*encoded);
    if (!decoded.ok()) return bad_frame(decoded.status());
    return (*sink.vertices)(*next, *std::move(decoded));
  };
  while (started && call->Read(&response)) {
    if (!response.has_frame() || response.frame().index() != *next) {
      callback_error = absl::InternalError(absl::StrCat(
          "server answered frame ", response.frame().index(), " while ", *next, " was due"));
      break;
    }
    callback_error = deliver(response.frame());
    if (!callback_error.ok()) break;
    ++st.frames;
    absl::MutexLock lock(&flow.mutex);
    flow.acknowledged = ++*next;
  }
  if (!callback_error.ok()) context.TryCancel();
  {
    absl::MutexLock lock(&flow.mutex);
    flow.stop_writing = true;
  }
  writer.join();
  st.bytes_sent += bytes_sent;
  *call_status = call->Finish();
  if (!callback_error.ok()) return callback_error;
  absl::MutexLock lock(&flow.mutex);
  return flow.source_error;
}

absl::Status Client::Stream(const MeshRef& source, const MeshRef& target, const FrameSource& frames,
                            const v1::TransferOptions& options, const FrameCallback& on_frame,
                            StreamStats* stats) {
  return StreamResults(source, target, frames, options, {.vertices = &on_frame}, stats);
}

absl::Status Client::StreamPartMotion(const MeshRef& source, const MeshRef& target,
                                      const FrameSource& frames, v1::TransferOptions options,
                                      const PartMotionCallback& on_motion, StreamStats* stats) {
  options.set_output(v1::FRAME_OUTPUT_PART_TRANSFORMS);
  return StreamResults(source, target, frames, options, {.motion = &on_motion}, stats);
}

absl::Status Client::StreamResults(const MeshRef& source, const MeshRef& target,
                                   const FrameSource& frames, const v1::TransferOptions& options,
                                   const ResultSink& sink, StreamStats* stats) {
  StreamStats local;
  StreamStats& st = stats != nullptr ? *stats : local;
  const std::vector<const MeshRef*> meshes = {&source, &target};
  RIGLESS_ASSIGN_OR_RETURN(int uploaded, EnsureMeshes(meshes, target.id));
  (void)uploaded;
  const QuantizationBox source_box = BoxAround(source.mesh.vertices);
  RIGLESS_ASSIGN_OR_RETURN(const FrameCodecOptions source_coding,
                           SourceCoding(impl_->options, source, source_box));

  // A call that breaks is resumed on a new one from the first frame not delivered yet.
  Retrier retrier(*impl_, meshes, target.id, &st.reuploads);
  uint64_t next = 0;
  while (next < frames.count) {
    const uint64_t first = next;
    grpc::Status status;
    RIGLESS_RETURN_IF_ERROR(impl_->StreamCall(source, target, source_box, source_coding, frames,
                                              options, sink, &next, st, &status));
    if (next >= frames.count) break;
    if (status.ok()) {
      return absl::InternalError(
          absl::StrCat("server ended the stream at frame ", next, " of ", frames.count));
    }
    if (next > first) retrier.Progress();
    if (!retrier.Again(&status)) {
      return FromGrpcStatus(
          status, absl::StrCat("StreamTransfer (frame ", next, " of ", frames.count, ", after ",
                               retrier.failures(), " failed attempts)"));
    }
    ++st.resumes;
  }
  return absl::OkStatus();
}

absl::StatusOr<v1::ModelInfo> Client::ModelInfo() {
  grpc::ClientContext context;
  impl_->Setup(&context, impl_->options.call_timeout, "");
  v1::ModelInfo info;
  grpc::Status status = impl_->stub->GetModelInfo(&context, v1::GetModelInfoRequest(), &info);
  if (!status.ok()) return FromGrpcStatus(status, "GetModelInfo");
  return info;
}

absl::StatusOr<std::string> Client::Health(std::chrono::milliseconds timeout) {
  grpc::ClientContext context;
  impl_->Setup(&context, timeout, "");
  auto stub = grpc::health::v1::Health::NewStub(impl_->channel);
  grpc::health::v1::HealthCheckResponse response;
  grpc::Status status = stub->Check(&context, grpc::health::v1::HealthCheckRequest(), &response);
  if (!status.ok()) return FromGrpcStatus(status, "health check");
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(response.status());
}

absl::StatusOr<v1::GetSkinningResponse> Client::Skinning(const MeshRef& mesh) {
  RIGLESS_ASSIGN_OR_RETURN(int uploaded, EnsureMeshes({&mesh}, mesh.id));
  (void)uploaded;
  v1::GetSkinningRequest request;
  request.set_mesh_id(mesh.id);
  Retrier retrier(*impl_, {&mesh}, mesh.id);
  grpc::Status status;
  do {
    grpc::ClientContext context;
    impl_->Setup(&context, impl_->options.call_timeout, mesh.id);
    v1::GetSkinningResponse response;
    status = impl_->stub->GetSkinning(&context, request, &response);
    if (status.ok()) return response;
  } while (retrier.Again(&status));
  return FromGrpcStatus(status, "GetSkinning");
}

}  // namespace rigless
