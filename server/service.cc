#include "server/service.h"

#include <openssl/crypto.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <memory>
#include <optional>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"
#include "core/codec/content_hash.h"
#include "core/codec/frame_codec.h"
#include "server/errors.h"
#include "server/log.h"
#include "wire/wire.h"

namespace rigless::server {
namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Upload chunks above this are rejected: it keeps every message far below gRPC's 4 MiB.
constexpr size_t kMaxChunkBytes = size_t{1} << 20;

std::string ShortId(const std::string& id) { return id.substr(0, 12); }

grpc::Status InvalidRequest(const std::string& message, const std::string& field) {
  v1::ErrorDetail detail = Detail(wire::kInvalidRequest);
  detail.set_field(field);
  return MakeError(grpc::StatusCode::INVALID_ARGUMENT, message, std::move(detail));
}

grpc::Status LimitExceeded(const std::string& message, uint64_t limit) {
  v1::ErrorDetail detail = Detail(wire::kLimitExceeded);
  detail.set_limit(limit);
  return MakeError(grpc::StatusCode::RESOURCE_EXHAUSTED, message, std::move(detail));
}

// A frame queue that is full drains in a frame time or so: a short hint.
constexpr uint64_t kQueueFullRetryMs = 100;
// A replica at --max-streams frees a slot when one of its streams ends.
constexpr uint64_t kStreamsFullRetryMs = 1000;

grpc::Status QueueFull(uint64_t resume_index) {
  v1::ErrorDetail detail = Detail(wire::kQueueFull);
  detail.set_last_frame_index(resume_index);
  detail.set_retry_after_ms(kQueueFullRetryMs);
  return MakeError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                   "every worker is busy and the queue is full; retry with backoff or on "
                   "another replica",
                   std::move(detail));
}

// The preparation queue refused a new mesh (PrepareQueue::Submit): the same reason as a
// full frame queue, with the queue's own estimate of when to come back.
grpc::Status PrepareQueueFull(const PrepareQueue& queue, const absl::Status& refusal) {
  const std::chrono::milliseconds after = queue.retry_after();
  v1::ErrorDetail detail = Detail(wire::kQueueFull);
  detail.set_limit(static_cast<uint64_t>(queue.options().queue_capacity));
  detail.set_retry_after_ms(static_cast<uint64_t>(after.count()));
  return MakeError(
      grpc::StatusCode::RESOURCE_EXHAUSTED,
      absl::StrCat(refusal.message(), "; retry in ", static_cast<double>(after.count()) / 1000,
                   " s or on another replica"),
      std::move(detail));
}

// An error of a preparation (PrepareQueue::Waiter::done) as the caller's answer.
grpc::Status PrepareError(const absl::Status& status, const std::string& id,
                          const PrepareQueue& queue) {
  if (absl::IsNotFound(status)) return MeshNotFound({id});
  if (absl::IsCancelled(status)) {
    return grpc::Status(grpc::StatusCode::CANCELLED, std::string(status.message()));
  }
  if (absl::IsDeadlineExceeded(status)) {
    v1::ErrorDetail detail = Detail(wire::kLimitExceeded);
    detail.set_limit(static_cast<uint64_t>(queue.options().timeout.count()));
    return ToGrpcStatus(status, std::move(detail));
  }
  return ToGrpcStatus(status, Detail(wire::kInvalidMesh));
}

// Logs a refused or failed call at warning, with what an operator needs to find the cause
// and the caller: method, gRPC code, ErrorDetail reason, message, mesh (id prefixes) and
// client (the peer address: behind a proxy, the proxy's).
void LogFailure(std::string_view event, std::string_view method, const grpc::Status& status,
                const grpc::CallbackServerContext* context, const std::string& mesh) {
  v1::ErrorDetail detail;
  const std::string reason = wire::ErrorDetailOf(status, &detail) ? detail.reason() : "";
  Log(LogLevel::kWarning, event,
      {{"method", std::string(method)},
       {"code", std::string(StatusCodeName(status.error_code()))},
       {"reason", reason},
       {"message", status.error_message().substr(0, 300)},
       {"mesh", mesh},
       {"client", context != nullptr ? context->peer() : std::string()}});
}

std::string Seconds(std::chrono::milliseconds d) {
  return absl::StrCat(static_cast<double>(d.count()) / 1000);
}

// Arms `watch` for a wait on the client of at most `timeout` (0: unbounded), and never past
// `cap` (then the wait is reported as `cap_what`).
void ArmWait(CallWatchdog::Watch& watch, std::chrono::milliseconds timeout, std::string what,
             Clock::time_point cap = Clock::time_point::max(), std::string cap_what = {}) {
  Clock::time_point deadline = Clock::time_point::max();
  if (timeout.count() > 0) deadline = Clock::now() + timeout;
  if (cap < deadline) {
    deadline = cap;
    what = std::move(cap_what);
  }
  if (deadline != Clock::time_point::max()) watch.Arm(deadline, std::move(what));
}

// A call the watchdog cancelled because the client made no progress (logged: the client
// itself only sees the cancellation).
grpc::Status ClientTimedOut(std::string_view method, const std::string& what) {
  Log(LogLevel::kWarning, "client_timeout",
      {{"method", std::string(method)}, {"waiting_for", what}});
  return MakeError(grpc::StatusCode::DEADLINE_EXCEEDED,
                   absl::StrCat("cancelled: the client sent nothing in time; waited for ", what),
                   Detail(wire::kLimitExceeded));
}

grpc::Status CheckMeshId(const std::string& id, const std::string& field) {
  if (!IsSha256Hex(id)) {
    return InvalidRequest(
        absl::StrCat(field, " '", id.substr(0, 80),
                     "' is not a mesh id (64 lower-case hex digits: SHA-256 of the Draco bytes)"),
        field);
  }
  return grpc::Status::OK;
}

// Prepared meshes, found without blocking the calling thread: meshes cached prepared are
// pinned at once; meshes cached only as uploads (evicted, or being built) are prepared on
// the preparation threads. `done` runs exactly once with the handles in the order of `ids`
// (or an error): inline when nothing had to be built or a lookup failed at once (NOT_FOUND
// names every missing id), otherwise on a preparation thread. `gone` says whether the
// caller has been cancelled (the preparation stops when every caller has gone).
using Acquired = std::function<void(const grpc::Status&, std::vector<PreparedHandle>)>;

void AcquireMeshes(RetargetService& service, const std::vector<std::string>& ids,
                   std::function<bool()> gone, Acquired done) {
  struct Acquisition {
    absl::Mutex mutex;
    std::vector<PreparedHandle> handles ABSL_GUARDED_BY(mutex);
    int pending ABSL_GUARDED_BY(mutex) = 0;
    grpc::Status error ABSL_GUARDED_BY(mutex);
    Acquired done;

    // The preparation of `id` ended: `prepared` for every place of `id` in `ids`, or
    // `failure` (the first one is kept). The last one calls `done` (outside the mutex) with
    // the handles or that first failure.
    void Finished(const std::vector<std::string>& ids, const std::string& id,
                  const PreparedHandle& prepared, const grpc::Status& failure)
        ABSL_LOCKS_EXCLUDED(mutex) {
      std::vector<PreparedHandle> result;
      grpc::Status status;
      {
        absl::MutexLock lock(&mutex);
        if (!failure.ok()) {
          if (error.ok()) error = failure;
        } else {
          for (size_t i = 0; i < ids.size(); ++i) {
            if (ids[i] == id) handles[i] = prepared;
          }
        }
        if (--pending > 0) return;
        status = error;
        result = std::move(handles);
      }
      if (!status.ok()) return done(status, {});
      done(grpc::Status::OK, std::move(result));
    }
  };
  std::vector<PreparedHandle> handles(ids.size());
  std::vector<std::string> missing, to_build;
  for (size_t i = 0; i < ids.size(); ++i) {
    absl::StatusOr<PreparedHandle> got = service.cache().Peek(ids[i]);
    if (got.ok()) {
      handles[i] = *std::move(got);
    } else if (absl::IsNotFound(got.status())) {
      if (std::find(missing.begin(), missing.end(), ids[i]) == missing.end())
        missing.push_back(ids[i]);
    } else if (std::find(to_build.begin(), to_build.end(), ids[i]) == to_build.end()) {
      to_build.push_back(ids[i]);
    }
  }
  if (!missing.empty()) return done(MeshNotFound(missing), {});
  if (to_build.empty()) return done(grpc::Status::OK, std::move(handles));
  auto a = std::make_shared<Acquisition>();
  a->done = std::move(done);
  {
    absl::MutexLock lock(&a->mutex);
    a->handles = std::move(handles);
    a->pending = static_cast<int>(to_build.size());
  }
  PrepareQueue& queue = service.prepare();
  for (const std::string& id : to_build) {
    PrepareQueue::Waiter waiter;
    waiter.gone = gone;
    waiter.done = [a, ids, id, &queue](absl::StatusOr<PreparedHandle> result) {
      if (result.ok()) return a->Finished(ids, id, *result, grpc::Status::OK);
      a->Finished(ids, id, nullptr, PrepareError(result.status(), id, queue));
    };
    if (absl::Status refused = queue.Submit(id, std::nullopt, std::move(waiter)); !refused.ok()) {
      a->Finished(ids, id, nullptr, PrepareQueueFull(queue, refused));
    }
  }
}

// Checks the ids of a transfer; then AcquireMeshes of source and target.
grpc::Status CheckPair(const std::string& source_id, const std::string& target_id) {
  if (grpc::Status s = CheckMeshId(source_id, "source_mesh_id"); !s.ok()) return s;
  return CheckMeshId(target_id, "target_mesh_id");
}

grpc::Status ToFrameOptions(const v1::TransferOptions& in, int max_refine_iterations,
                            FrameOptions* out) {
  if (in.refine_iterations() > static_cast<uint32_t>(max_refine_iterations)) {
    return InvalidRequest(absl::StrCat("options.refine_iterations is ", in.refine_iterations(),
                                       "; at most ", max_refine_iterations),
                          "options.refine_iterations");
  }
  if (!(in.temporal_smoothing() >= 0 && in.temporal_smoothing() <= 0.95f)) {
    return InvalidRequest(absl::StrCat("options.temporal_smoothing is ", in.temporal_smoothing(),
                                       "; it must be in [0, 0.95]"),
                          "options.temporal_smoothing");
  }
  if (!v1::FrameOutput_IsValid(in.output())) {
    return InvalidRequest(absl::StrCat("options.output is ", in.output(),
                                       "; known are FRAME_OUTPUT_VERTICES (0) and "
                                       "FRAME_OUTPUT_PART_TRANSFORMS (1)"),
                          "options.output");
  }
  out->use_decoder = !in.analytic();
  out->refine.iterations = static_cast<int>(in.refine_iterations());
  return grpc::Status::OK;
}

// The stream box of a target: fixed from its rest mesh so delta coding works across
// frames; a pose far outside it is sent raw, never clamped.
QuantizationBox TargetBox(const PreparedMesh& target) { return BoxAround(target.mesh.vertices); }

void CopyTimings(const FrameTimings& t, double queue, double decode, double encode,
                 v1::StageTimings* out) {
  out->set_queue(queue);
  out->set_decode(decode);
  out->set_encoder(t.encoder);
  out->set_kabsch(t.kabsch);
  out->set_decoder(t.decoder);
  out->set_lbs(t.lbs + t.refine + t.features);
  out->set_encode(encode);
}

// What a transfer needs once its meshes are here, the same for Transfer (one key frame) and
// StreamTransfer: the options, the decoder of the source frames, the encoder of the results
// in the resolved output coding, for a stream the temporal filter, and for a transforms
// stream (FRAME_OUTPUT_PART_TRANSFORMS) the quantisation of the part transforms and the
// target's serialized skin, sent once in skin_chunk responses.
struct TransferSetup {
  FrameOptions options;
  std::optional<FrameDecoder> decoder;
  std::optional<FrameEncoder> encoder;
  std::optional<PartTransformFilter> filter;  // options.filter points here
  std::optional<v1::PartTransformCoding> transform_coding;
  std::string skin;
};

// Where a frame's result goes: the target's coded vertices, or (a transforms stream) its
// quantised part transforms.
struct FrameResult {
  v1::EncodedPositions* positions = nullptr;
  v1::QuantizedPartTransforms* part_transforms = nullptr;
  v1::StageTimings* timings = nullptr;
};

// One frame through decode → Retargeter::RetargetFrame → encode, or for a transforms stream
// decode → Retargeter::PartMotion → quantise. `index` names the frame in errors (and in the
// detail, so a client can resume).
grpc::Status RunFrame(RetargetService& service, const PreparedMesh& source,
                      const PreparedMesh& target, TransferSetup& setup,
                      const v1::EncodedPositions& positions, uint64_t index, double queue_seconds,
                      const FrameResult& out) {
  const FrameOptions& options = setup.options;
  auto frame_error = [&](const std::string& message) {
    v1::ErrorDetail detail = Detail(wire::kInvalidFrame);
    detail.set_frame_index(index);
    detail.set_last_frame_index(index);
    return MakeError(grpc::StatusCode::INVALID_ARGUMENT, message, std::move(detail));
  };
  Clock::time_point start = Clock::now();
  absl::StatusOr<EncodedFrame> encoded = wire::FrameFromProto(positions);
  if (!encoded.ok())
    return frame_error(absl::StrCat("frame ", index, ": ", encoded.status().message()));
  if (encoded->vertex_count != source.mesh.num_vertices()) {
    // source.name is "mesh <id prefix>" (the cache's builder names it).
    return frame_error(absl::StrCat("frame ", index, " has ", encoded->vertex_count,
                                    " vertices; source ", source.name, " has ",
                                    source.mesh.num_vertices()));
  }
  absl::StatusOr<Vertices> posed = setup.decoder->Decode(*encoded);
  if (!posed.ok())
    return frame_error(absl::StrCat("frame ", index, ": ", posed.status().message()));
  const double decode_seconds = Since(start);

  auto encoding_error = [&](const absl::Status& status) {
    v1::ErrorDetail detail = Detail(wire::kInternal);
    detail.set_frame_index(index);
    return MakeError(grpc::StatusCode::INTERNAL,
                     absl::StrCat("frame ", index, ": result encoding: ", status.message()),
                     std::move(detail));
  };
  FrameTimings t;
  double encode_seconds = 0;
  if (setup.transform_coding.has_value()) {
    absl::StatusOr<PartTransforms> motion =
        service.retargeter().PartMotion(source, *posed, target, options, &t);
    if (!motion.ok()) {
      return frame_error(absl::StrCat("frame ", index, ": ", motion.status().message()));
    }
    start = Clock::now();
    if (absl::Status s =
            wire::PartTransformsToProto(*motion, *setup.transform_coding, out.part_transforms);
        !s.ok()) {
      return encoding_error(s);
    }
    encode_seconds = Since(start);
  } else {
    absl::StatusOr<Vertices> result =
        service.retargeter().RetargetFrame(source, *posed, target, options, &t);
    if (!result.ok()) {
      return frame_error(absl::StrCat("frame ", index, ": ", result.status().message()));
    }
    start = Clock::now();
    absl::StatusOr<EncodedFrame> coded = setup.encoder->Encode(*result);
    if (!coded.ok()) return encoding_error(coded.status());
    wire::FrameToProto(*coded, out.positions);
    encode_seconds = Since(start);
  }

  CopyTimings(t, queue_seconds, decode_seconds, encode_seconds, out.timings);
  ServiceMetrics& m = service.metrics();
  m.Stage("decode", decode_seconds);
  m.Stage("encoder", t.encoder);
  m.Stage("kabsch", t.kabsch);
  m.Stage("decoder", t.decoder);
  if (options.refine.iterations > 0) m.Stage("refine", t.refine);
  m.Stage("lbs", t.lbs + t.features);
  m.Stage("codec", encode_seconds);
  m.Frame();
  return grpc::Status::OK;
}

// A decoder for source frames: quantised frames need the request's box; raw ones any box.
grpc::Status MakeSourceDecoder(const v1::QuantizationBox& box, bool box_required,
                               const FrameCodecOptions& coding, std::optional<FrameDecoder>* out) {
  QuantizationBox b{Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(1, 1, 1)};
  if (box_required || box.min_size() > 0) {
    absl::StatusOr<QuantizationBox> parsed = wire::BoxFromProto(box, "source_box");
    if (!parsed.ok()) return InvalidRequest(std::string(parsed.status().message()), "source_box");
    b = *parsed;
  }
  absl::StatusOr<FrameDecoder> decoder = FrameDecoder::Create(b, coding);
  if (!decoder.ok()) return InvalidRequest(std::string(decoder.status().message()), "source_box");
  out->emplace(*std::move(decoder));
  return grpc::Status::OK;
}

// Also sets *max_error to the error bound of the resolved coding (half its step), in the
// target's units.
grpc::Status MakeTargetEncoder(const PreparedMesh& target, const v1::TransferOptions& options,
                               bool allow_delta, std::optional<FrameEncoder>* out,
                               v1::QuantizationBox* box_out, v1::FrameCoding* coding_out,
                               double* max_error) {
  // Unset: an error bound of 1e-4 of the target's height, resolved to a step on its box.
  const v1::FrameCoding requested =
      options.has_output_coding() ? options.output_coding() : wire::DefaultOutputCoding();
  const QuantizationBox box = TargetBox(target);
  absl::StatusOr<FrameCodecOptions> coding = wire::ResolveCoding(
      requested, "options.output_coding", wire::MeshHeight(target.mesh.vertices), box);
  if (!coding.ok()) {
    return InvalidRequest(std::string(coding.status().message()), "options.output_coding");
  }
  if (!allow_delta) coding->delta = false;
  absl::StatusOr<FrameEncoder> encoder = FrameEncoder::Create(box, *coding);
  if (!encoder.ok()) {
    // Only a step too fine for this target's box gets here (bits were checked above).
    return InvalidRequest(
        absl::StrCat("options.output_coding on this target: ", encoder.status().message()),
        "options.output_coding");
  }
  out->emplace(*std::move(encoder));
  *max_error = QuantizationStep(box, *coding) / 2;
  wire::BoxToProto(box, box_out);
  if (coding_out != nullptr) {
    wire::CodingToProto(*coding, coding_out);
    coding_out->set_max_error_of_height(requested.max_error_of_height());
  }
  return grpc::Status::OK;
}

// The TransferSetup of a request: a quantised source frame needs the request's box
// (`source_box_required`); the resolved output coding's box and coding are written to
// `target_box` / `target_coding` for the answer. `stream` also allows delta coding of the
// results, the temporal filter and the transforms output, and names the fields "header.…"
// in errors.
grpc::Status SetUpTransfer(const RetargetService& service, const PreparedMesh& target,
                           const v1::TransferOptions& options,
                           const v1::QuantizationBox& source_box,
                           const v1::FrameCoding& source_coding, bool source_box_required,
                           bool stream, TransferSetup* out, v1::QuantizationBox* target_box,
                           v1::FrameCoding* target_coding) {
  if (grpc::Status s =
          ToFrameOptions(options, service.options().max_refine_iterations, &out->options);
      !s.ok()) {
    return s;
  }
  // The decoder follows the encoding each frame announces; box and bits come from here.
  const std::string field = stream ? "header.source_coding" : "source_coding";
  absl::StatusOr<FrameCodecOptions> coding = wire::CodingFromProto(source_coding, field);
  if (!coding.ok()) return InvalidRequest(std::string(coding.status().message()), field);
  if (grpc::Status s = MakeSourceDecoder(source_box, source_box_required, *coding, &out->decoder);
      !s.ok()) {
    return s;
  }
  double max_error = 0;
  if (grpc::Status s = MakeTargetEncoder(target, options, /*allow_delta=*/stream, &out->encoder,
                                         target_box, target_coding, &max_error);
      !s.ok()) {
    return s;
  }
  if (stream && options.output() == v1::FRAME_OUTPUT_PART_TRANSFORMS) {
    // O(vertices), once per stream: the skin as the server's own LBS would use it.
    const wire::TargetSkin skin{target.normalized_vertices, target.weights, target.centres,
                                target.normalization.centre, target.normalization.scale};
    absl::StatusOr<v1::PartTransformCoding> coding = wire::PartTransformCodingFor(max_error, skin);
    if (!coding.ok()) {
      return InvalidRequest(
          absl::StrCat("options.output_coding for part transforms: ", coding.status().message()),
          "options.output_coding");
    }
    out->transform_coding = *coding;
    v1::PartSkin proto;
    if (absl::Status s = wire::SkinToProto(skin, &proto); !s.ok()) {
      return wire::ToGrpcStatus(s, Detail(wire::kInternal));
    }
    proto.SerializeToString(&out->skin);
  }
  if (stream && options.temporal_smoothing() > 0) {
    absl::StatusOr<PartTransformFilter> filter =
        PartTransformFilter::Create({.smoothing = options.temporal_smoothing()});
    if (!filter.ok()) {
      return InvalidRequest(std::string(filter.status().message()), "options.temporal_smoothing");
    }
    out->filter.emplace(*std::move(filter));
    out->options.filter = &*out->filter;
  }
  return grpc::Status::OK;
}

// Finishes a unary call, counts it and logs a failure.
void FinishUnary(RetargetService& service, grpc::ServerUnaryReactor* reactor,
                 const grpc::CallbackServerContext* context, std::string_view method,
                 const grpc::Status& status, size_t response_bytes, Clock::time_point started,
                 const std::string& mesh = {}) {
  service.metrics().Request(method, status.error_code(), Since(started));
  if (status.ok()) {
    service.metrics().Sent(response_bytes);
  } else {
    LogFailure("call_failed", method, status, context, mesh);
  }
  service.CallFinished();
  reactor->Finish(status);
}

// ---------------------------------------------------------------------------------------
// What both streaming reactors do around their own protocol: the call counts in
// calls_in_flight from construction to OnDone; a watchdog watch cancels it when the client
// makes no progress in time; its end is counted by method and code. Base is gRPC's
// ServerReadReactor or ServerBidiReactor.

template <typename Base>
class CallReactor : public Base {
 public:
  void OnCancel() override { cancelled_.store(true); }

 protected:
  CallReactor(RetargetService* service, grpc::CallbackServerContext* context,
              std::string_view method)
      : service_(*service),
        context_(context),
        method_(method),
        opened_(Clock::now()),
        watch_(service_.watchdog().Add([context] { context->TryCancel(); })) {
    service_.CallStarted();
  }

  // After a failed read or write: the error when the watchdog's deadline cut the call or
  // the client cancelled it; nullopt otherwise (a read that failed because the client
  // half-closed).
  std::optional<grpc::Status> Interrupted() const {
    if (std::string what = watch_->expired(); !what.empty()) return ClientTimedOut(method_, what);
    if (context_->IsCancelled()) return grpc::Status::CANCELLED;
    return std::nullopt;
  }

  // Counts the call by method and code and finishes it.
  void FinishCall(const grpc::Status& status) {
    service_.metrics().Request(method_, status.error_code(), Since(opened_));
    this->Finish(status);
  }

  // OnDone's share: the watch can no longer fire, the call is no longer in flight.
  void EndCall() {
    service_.watchdog().Remove(*watch_);
    service_.CallFinished();
  }

  RetargetService& service_;
  grpc::CallbackServerContext* const context_;
  const std::string_view method_;
  const Clock::time_point opened_;
  std::atomic<bool> cancelled_{false};
  const std::shared_ptr<CallWatchdog::Watch> watch_;
};

// ---------------------------------------------------------------------------------------
// UploadMesh

class UploadReactor final : public CallReactor<grpc::ServerReadReactor<v1::UploadMeshRequest>> {
 public:
  UploadReactor(RetargetService* service, grpc::CallbackServerContext* context,
                v1::UploadMeshResponse* response)
      : CallReactor(service, context, "UploadMesh"), response_(response) {
    if (grpc::Status auth = service_.Admit(context); !auth.ok()) {
      Done(auth);
      return;
    }
    const ServiceOptions& o = service_.options();
    if (o.upload_timeout.count() > 0) upload_deadline_ = Clock::now() + o.upload_timeout;
    ArmWait(*watch_, o.first_message_timeout,
            absl::StrCat("the upload header (--first-message-timeout ",
                         Seconds(o.first_message_timeout), " s)"),
            upload_deadline_, UploadWhat());
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    watch_->Disarm();
    if (!ok) {
      if (std::optional<grpc::Status> interrupted = Interrupted()) return Done(*interrupted);
      return EndOfUpload();
    }
    service_.metrics().Received(request_.ByteSizeLong());
    if (!have_header_) {
      if (!request_.has_header()) {
        return Done(InvalidRequest("the first UploadMesh message must be a header", "header"));
      }
      header_ = request_.header();
      have_header_ = true;
      if (grpc::Status s = CheckMeshId(header_.mesh_id(), "header.mesh_id"); !s.ok())
        return Done(s);
      if (header_.total_bytes() == 0) {
        return Done(InvalidRequest("header.total_bytes is 0", "header.total_bytes"));
      }
      if (header_.total_bytes() > service_.options().max_upload_bytes) {
        return Done(LimitExceeded(
            absl::StrCat("upload of ", Name(), " is ", header_.total_bytes(),
                         " bytes; the limit is ", service_.options().max_upload_bytes),
            service_.options().max_upload_bytes));
      }
      if (service_.cache().Contains(header_.mesh_id())) {
        // The bytes are not needed: answer now (the client stops sending).
        return Prepare(/*bytes=*/std::nullopt);
      }
      bytes_.reserve(header_.total_bytes());
      ReadNextChunk();
      return;
    }
    if (!request_.has_chunk()) {
      return Done(InvalidRequest("after the header, UploadMesh messages must be chunks", "chunk"));
    }
    if (request_.chunk().size() > kMaxChunkBytes) {
      return Done(LimitExceeded(absl::StrCat("upload chunk of ", request_.chunk().size(),
                                             " bytes; chunks are at most ", kMaxChunkBytes),
                                kMaxChunkBytes));
    }
    if (bytes_.size() + request_.chunk().size() > header_.total_bytes()) {
      return Done(InvalidRequest(absl::StrCat("upload of ", Name(), " sent more than the ",
                                              header_.total_bytes(), " bytes its header announced"),
                                 "chunk"));
    }
    bytes_.append(request_.chunk());
    ReadNextChunk();
  }

  void OnDone() override {
    EndCall();
    delete this;
  }

 private:
  std::string UploadWhat() const {
    return absl::StrCat("the whole upload (--upload-timeout ",
                        Seconds(service_.options().upload_timeout), " s)");
  }

  void ReadNextChunk() {
    const std::chrono::milliseconds idle = service_.options().idle_timeout;
    ArmWait(*watch_, idle,
            absl::StrCat("upload chunk ", bytes_.size(), "/", header_.total_bytes(),
                         " bytes (--idle-timeout ", Seconds(idle), " s)"),
            upload_deadline_, UploadWhat());
    StartRead(&request_);
  }

  std::string Name() const {
    return header_.name().empty() ? ShortId(header_.mesh_id())
                                  : absl::StrCat("'", header_.name().substr(0, 80), "' (",
                                                 ShortId(header_.mesh_id()), ")");
  }

  void EndOfUpload() {
    if (!have_header_) return Done(InvalidRequest("UploadMesh ended before its header", "header"));
    if (bytes_.size() != header_.total_bytes()) {
      return Done(InvalidRequest(absl::StrCat("upload of ", Name(), " ended after ", bytes_.size(),
                                              " of ", header_.total_bytes(), " bytes"),
                                 "chunk"));
    }
    const std::string actual = Sha256Hex(bytes_);
    if (actual != header_.mesh_id()) {
      v1::ErrorDetail detail = Detail(wire::kHashMismatch);
      detail.set_field("header.mesh_id");
      return Done(MakeError(grpc::StatusCode::INVALID_ARGUMENT,
                            absl::StrCat("upload of ", Name(), ": the bytes hash to ", actual,
                                         ", not to the mesh id ", header_.mesh_id()),
                            std::move(detail)));
    }
    Prepare(std::move(bytes_));
  }

  // Decoding and preparation (0.1 s to minutes) run on the preparation threads, never on
  // gRPC's threads nor the frame workers; a mesh already prepared is answered at once.
  void Prepare(std::optional<std::string> bytes) {
    const bool already = !bytes.has_value();
    if (already) {
      absl::StatusOr<PreparedHandle> got = service_.cache().Peek(header_.mesh_id());
      if (got.ok()) return Answer(**got, /*already=*/true);
      if (absl::IsNotFound(got.status())) return Done(MeshNotFound({header_.mesh_id()}));
    }
    PrepareQueue& queue = service_.prepare();
    PrepareQueue::Waiter waiter;
    waiter.gone = [this] { return cancelled_.load(); };
    waiter.done = [this, already, &queue](absl::StatusOr<PreparedHandle> prepared) {
      if (!prepared.ok()) return Done(PrepareError(prepared.status(), header_.mesh_id(), queue));
      Answer(**prepared, already);
    };
    if (absl::Status refused = queue.Submit(header_.mesh_id(), std::move(bytes), std::move(waiter));
        !refused.ok()) {
      Done(PrepareQueueFull(queue, refused));
    }
  }

  void Answer(const PreparedMesh& mesh, bool already) {
    response_->set_mesh_id(header_.mesh_id());
    response_->set_vertex_count(static_cast<uint32_t>(mesh.mesh.num_vertices()));
    response_->set_face_count(static_cast<uint32_t>(mesh.mesh.num_faces()));
    response_->set_degenerate_faces_dropped(static_cast<uint32_t>(mesh.degenerate_faces_dropped));
    response_->set_proxy_vertex_count(static_cast<uint32_t>(mesh.proxy.mesh.num_vertices()));
    response_->set_already_present(already);
    response_->set_proxy_faces_left_out(static_cast<uint32_t>(mesh.proxy.refused_faces));
    if (!already && (mesh.proxy.refused_faces > 0 || mesh.degenerate_faces_dropped > 0)) {
      // What OpenMesh would have printed face by face (core/preprocess/proxy.cc), once, in words.
      Log(LogLevel::kWarning, "mesh_faces_left_out",
          {{"mesh", ShortId(header_.mesh_id())},
           {"name", header_.name().substr(0, 80)},
           {"degenerate_faces_dropped", mesh.degenerate_faces_dropped},
           {"proxy_faces_left_out", mesh.proxy.refused_faces},
           {"note",
            "zero-area faces are ignored; faces the network's stand-in mesh cannot hold (an edge "
            "of three or more faces, fans joined at one vertex) are left out of it, and their "
            "vertices take the weights of the surface nearest them"}});
    }
    Log(LogLevel::kInfo, "mesh_uploaded",
        {{"mesh", ShortId(header_.mesh_id())},
         {"name", header_.name().substr(0, 80)},
         {"vertices", mesh.mesh.num_vertices()},
         {"already_present", already}});
    Done(grpc::Status::OK);
  }

  void Done(const grpc::Status& status) {
    if (status.ok()) {
      service_.metrics().Sent(response_->ByteSizeLong());
    } else {
      // A refused upload names the mesh by id prefix and, when the client gave one, name.
      LogFailure("upload_failed", "UploadMesh", status, context_,
                 header_.mesh_id().empty() ? std::string() : Name());
    }
    FinishCall(status);
  }

  v1::UploadMeshResponse* response_;
  v1::UploadMeshRequest request_;
  v1::UploadHeader header_;
  bool have_header_ = false;
  std::string bytes_;
  Clock::time_point upload_deadline_ = Clock::time_point::max();
};

// ---------------------------------------------------------------------------------------
// StreamTransfer

class StreamReactor final
    : public CallReactor<
          grpc::ServerBidiReactor<v1::StreamTransferRequest, v1::StreamTransferResponse>> {
 public:
  StreamReactor(RetargetService* service, grpc::CallbackServerContext* context)
      : CallReactor(service, context, "StreamTransfer") {
    if (grpc::Status auth = service_.Admit(context); !auth.ok()) {
      Done(auth);
      return;
    }
    if (!service_.TryOpenStream()) {
      const int limit = service_.options().max_concurrent_streams;
      grpc::Status full =
          LimitExceeded(absl::StrCat("this replica already serves ", limit,
                                     " streams (its limit); retry later or elsewhere"),
                        static_cast<uint64_t>(limit));
      // Unlike a request over a limit, this one can succeed later: the hint says so.
      v1::ErrorDetail detail;
      wire::ErrorDetailOf(full, &detail);
      detail.set_retry_after_ms(kStreamsFullRetryMs);
      Done(MakeError(full.error_code(), full.error_message(), std::move(detail)));
      return;
    }
    holds_slot_ = true;
    service_.metrics().StreamsInFlight(1);
    const std::chrono::milliseconds first = service_.options().first_message_timeout;
    ArmWait(*watch_, first,
            absl::StrCat("the stream header (--first-message-timeout ", Seconds(first), " s)"));
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    watch_->Disarm();
    if (!ok) {
      if (std::optional<grpc::Status> interrupted = Interrupted()) return Done(*interrupted);
      if (!started_) return Done(InvalidRequest("stream closed before its header", "header"));
      return Done(grpc::Status::OK);  // the client half-closed after its last frame
    }
    service_.metrics().Received(request_.ByteSizeLong());
    if (!started_) {
      if (!request_.has_header()) {
        return Done(InvalidRequest("the first StreamTransfer message must be a header", "header"));
      }
      return Begin(request_.header());
    }
    if (!request_.has_frame()) {
      return Done(
          InvalidRequest("after the header, StreamTransfer messages must be frames", "frame"));
    }
    const uint64_t index = request_.frame().index();
    if (index != next_index_) {
      v1::ErrorDetail detail = Detail(wire::kFrameOutOfOrder);
      detail.set_frame_index(index);
      detail.set_last_frame_index(next_index_);
      return Done(
          MakeError(grpc::StatusCode::INVALID_ARGUMENT,
                    absl::StrCat("frame index ", index, " received, expected ", next_index_,
                                 index < next_index_ ? " (a duplicate)" : " (frames were skipped)"),
                    std::move(detail)));
    }
    if (header_.frame_count() > 0 && frames_ >= header_.frame_count()) {
      return Done(
          InvalidRequest(absl::StrCat("frame ", index, " is beyond the ", header_.frame_count(),
                                      " frames the stream header announced"),
                         "frame"));
    }
    if (frames_ >= service_.options().max_frames_per_stream) {
      return Done(LimitExceeded(absl::StrCat("stream reached its limit of ",
                                             service_.options().max_frames_per_stream, " frames"),
                                service_.options().max_frames_per_stream));
    }
    service_.metrics().FramesInFlight(1);
    frame_in_flight_ = true;
    Submit([this] { return Compute(); });
  }

  void OnWriteDone(bool ok) override {
    watch_->Disarm();
    if (!ok) {
      if (std::optional<grpc::Status> interrupted = Interrupted()) return Done(*interrupted);
      return Done(grpc::Status(grpc::StatusCode::CANCELLED, "client went away"));
    }
    // A transforms stream sends the target's skin after StreamStarted, before any frame.
    if (skin_sent_ < setup_.skin.size()) {
      const size_t n = std::min(kSkinChunkBytes, setup_.skin.size() - skin_sent_);
      response_.set_skin_chunk(setup_.skin.substr(skin_sent_, n));
      skin_sent_ += n;
      if (skin_sent_ == setup_.skin.size()) {  // the last chunk: the skin is no longer needed
        std::string().swap(setup_.skin);
        skin_sent_ = 0;
      }
      return WriteResponse();
    }
    const std::chrono::milliseconds idle = service_.options().idle_timeout;
    ArmWait(*watch_, idle,
            absl::StrCat("frame ", next_index_, " (--idle-timeout ", Seconds(idle), " s)"));
    StartRead(&request_);
  }

  void OnDone() override {
    if (holds_slot_) {
      service_.CloseStream();
      service_.metrics().StreamsInFlight(-1);
    }
    if (final_status_.ok()) {
      Log(LogLevel::kInfo, "stream_done",
          {{"source", ShortId(header_.source_mesh_id())},
           {"target", ShortId(header_.target_mesh_id())},
           {"frames", static_cast<unsigned long long>(frames_)},
           {"seconds", Since(opened_)},
           {"code", "OK"}});
    } else {
      // A failed stream says why, with the same fields as every other failure.
      v1::ErrorDetail detail;
      const bool ours = wire::ErrorDetailOf(final_status_, &detail);
      Log(LogLevel::kWarning, "stream_done",
          {{"source", ShortId(header_.source_mesh_id())},
           {"target", ShortId(header_.target_mesh_id())},
           {"frames", static_cast<unsigned long long>(frames_)},
           {"seconds", Since(opened_)},
           {"code", std::string(StatusCodeName(final_status_.error_code()))},
           {"reason", ours ? detail.reason() : std::string()},
           {"message", final_status_.error_message().substr(0, 300)},
           {"mesh", absl::StrCat(ShortId(header_.source_mesh_id()), " -> ",
                                 ShortId(header_.target_mesh_id()))},
           {"client", client_}});
    }
    EndCall();
    delete this;
  }

 private:
  // Runs `work` on a worker; it fills response_ and returns OK to have it written.
  template <typename Work>
  void Submit(Work work) {
    const Clock::time_point queued = Clock::now();
    const bool accepted = service_.pool().TrySubmit([this, queued, work]() {
      queue_seconds_ = Since(queued);
      service_.metrics().Queue(queue_seconds_);
      if (cancelled_.load()) return Done(grpc::Status::CANCELLED);
      grpc::Status status = work();
      if (!status.ok()) return Done(status);
      if (frame_in_flight_) {
        frame_in_flight_ = false;
        service_.metrics().FramesInFlight(-1);
      }
      WriteResponse();
    });
    if (!accepted) Done(QueueFull(next_index_));
  }

  void WriteResponse() {
    service_.metrics().Sent(response_.ByteSizeLong());
    const std::chrono::milliseconds idle = service_.options().idle_timeout;
    ArmWait(*watch_, idle,
            absl::StrCat("the client to read its answers (--idle-timeout ", Seconds(idle), " s)"));
    StartWrite(&response_);
  }

  // The header: checked here (on gRPC's thread: nothing in it blocks), the meshes looked
  // up or prepared (AcquireMeshes), then Start (O(vertices) for the target's box) on a
  // worker and the StreamStarted answer.
  void Begin(const v1::StreamHeader& header) {
    header_ = header;
    FrameOptions checked;
    if (grpc::Status s =
            ToFrameOptions(header.options(), service_.options().max_refine_iterations, &checked);
        !s.ok()) {
      return Done(s);
    }
    if (header.frame_count() > service_.options().max_frames_per_stream) {
      return Done(LimitExceeded(
          absl::StrCat("header.frame_count is ", header.frame_count(),
                       "; a stream carries at most ", service_.options().max_frames_per_stream),
          service_.options().max_frames_per_stream));
    }
    if (grpc::Status s = CheckPair(header.source_mesh_id(), header.target_mesh_id()); !s.ok()) {
      return Done(s);
    }
    AcquireMeshes(
        service_, {header.source_mesh_id(), header.target_mesh_id()},
        [this] { return cancelled_.load(); },
        [this](const grpc::Status& status, std::vector<PreparedHandle> meshes) {
          if (!status.ok()) return Done(status);
          if (cancelled_.load()) return Done(grpc::Status::CANCELLED);
          source_ = std::move(meshes[0]);
          target_ = std::move(meshes[1]);
          Submit([this] { return Start(header_); });
        });
  }

  // The stream's setup once its meshes are here; fills StreamStarted.
  grpc::Status Start(const v1::StreamHeader& header) {
    v1::StreamStarted* started = response_.mutable_started();
    if (grpc::Status s = SetUpTransfer(service_, *target_, header.options(), header.source_box(),
                                       header.source_coding(), /*source_box_required=*/false,
                                       /*stream=*/true, &setup_, started->mutable_target_box(),
                                       started->mutable_target_coding());
        !s.ok()) {
      return s;
    }
    started->set_target_vertex_count(static_cast<uint32_t>(target_->mesh.num_vertices()));
    started->set_replica(service_.options().replica);
    if (setup_.transform_coding.has_value()) {
      started->set_skin_bytes(setup_.skin.size());
      *started->mutable_transform_coding() = *setup_.transform_coding;
    }
    next_index_ = header.first_frame_index();
    started_ = true;
    return grpc::Status::OK;
  }

  grpc::Status Compute() {
    const uint64_t index = next_index_;
    v1::TargetFrame* out = response_.mutable_frame();
    out->set_index(index);
    FrameResult result{.timings = out->mutable_timings()};
    if (setup_.transform_coding.has_value()) {
      result.part_transforms = out->mutable_part_transforms();
    } else {
      result.positions = out->mutable_positions();
    }
    grpc::Status status = RunFrame(service_, *source_, *target_, setup_,
                                   request_.frame().positions(), index, queue_seconds_, result);
    if (!status.ok()) return status;
    ++next_index_;
    ++frames_;
    return grpc::Status::OK;
  }

  void Done(const grpc::Status& status) {
    if (frame_in_flight_) {
      frame_in_flight_ = false;
      service_.metrics().FramesInFlight(-1);
    }
    final_status_ = status;
    if (!status.ok()) client_ = context_->peer();
    FinishCall(status);
  }

  // Bytes of setup_.skin written so far (in skin_chunk responses of at most 1 MiB).
  static constexpr size_t kSkinChunkBytes = size_t{1} << 20;
  size_t skin_sent_ = 0;
  bool holds_slot_ = false;
  bool started_ = false;
  bool frame_in_flight_ = false;
  uint64_t next_index_ = 0;
  uint64_t frames_ = 0;
  double queue_seconds_ = 0;
  grpc::Status final_status_;
  std::string client_;  // the peer, kept for the log of a failed stream
  v1::StreamHeader header_;
  v1::StreamTransferRequest request_;
  v1::StreamTransferResponse response_;
  PreparedHandle source_;
  PreparedHandle target_;
  TransferSetup setup_;  // set by Start, before the first frame
};

// Deadlines are enforced at most a tick late: an eighth of the shortest, 5-250 ms.
std::chrono::milliseconds WatchdogTick(const ServiceOptions& o) {
  std::chrono::milliseconds shortest(250 * 8);
  for (std::chrono::milliseconds t : {o.first_message_timeout, o.idle_timeout, o.upload_timeout}) {
    if (t.count() > 0) shortest = std::min(shortest, t);
  }
  return std::clamp(shortest / 8, std::chrono::milliseconds(5), std::chrono::milliseconds(250));
}

}  // namespace

RetargetService::RetargetService(const Retargeter* retargeter, MeshCache* cache, WorkerPool* pool,
                                 PrepareQueue* prepare, ServiceMetrics* metrics,
                                 ServiceOptions options, v1::ModelInfo model_info)
    : retargeter_(retargeter),
      cache_(cache),
      pool_(pool),
      prepare_(prepare),
      metrics_(metrics),
      options_(std::move(options)),
      model_info_(std::move(model_info)),
      watchdog_(WatchdogTick(options_)) {}

grpc::Status RetargetService::Admit(const grpc::CallbackServerContext* context) const {
  if (draining_.load()) {
    return MakeError(grpc::StatusCode::UNAVAILABLE,
                     "replica " + options_.replica + " is shutting down; retry elsewhere",
                     Detail(wire::kShuttingDown));
  }
  if (options_.auth_token.empty()) return grpc::Status::OK;
  const std::string expected = absl::StrCat("Bearer ", options_.auth_token);
  const auto& metadata = context->client_metadata();
  auto it = metadata.find("authorization");
  // Constant-time comparison: the time taken must not reveal how much of a guess matched.
  if (it != metadata.end() && it->second.size() == expected.size() &&
      CRYPTO_memcmp(it->second.data(), expected.data(), expected.size()) == 0) {
    return grpc::Status::OK;
  }
  return MakeError(grpc::StatusCode::UNAUTHENTICATED,
                   "missing or wrong bearer token (metadata 'authorization: Bearer <token>')",
                   Detail(wire::kUnauthenticated));
}

bool RetargetService::TryOpenStream() {
  int current = streams_.load();
  while (current < options_.max_concurrent_streams) {
    if (streams_.compare_exchange_weak(current, current + 1)) return true;
  }
  return false;
}

void RetargetService::CloseStream() { streams_.fetch_sub(1); }

grpc::ServerUnaryReactor* RetargetService::HasMeshes(grpc::CallbackServerContext* context,
                                                     const v1::HasMeshesRequest* request,
                                                     v1::HasMeshesResponse* response) {
  const Clock::time_point started = Clock::now();
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  CallStarted();
  metrics_->Received(request->ByteSizeLong());
  grpc::Status status = Admit(context);
  if (status.ok() && request->mesh_ids_size() > options_.max_ids_per_request) {
    status = LimitExceeded(absl::StrCat("HasMeshes got ", request->mesh_ids_size(),
                                        " ids; at most ", options_.max_ids_per_request),
                           static_cast<uint64_t>(options_.max_ids_per_request));
  }
  for (int i = 0; status.ok() && i < request->mesh_ids_size(); ++i) {
    const std::string& id = request->mesh_ids(i);
    status = CheckMeshId(id, absl::StrCat("mesh_ids[", i, "]"));
    if (!status.ok()) break;
    const bool present = cache_->Contains(id);
    metrics_->Lookup(present);
    if (!present) response->add_missing_mesh_ids(id);
  }
  FinishUnary(*this, reactor, context, "HasMeshes", status, response->ByteSizeLong(), started);
  return reactor;
}

grpc::ServerReadReactor<v1::UploadMeshRequest>* RetargetService::UploadMesh(
    grpc::CallbackServerContext* context, v1::UploadMeshResponse* response) {
  return new UploadReactor(this, context, response);
}

grpc::ServerUnaryReactor* RetargetService::Transfer(grpc::CallbackServerContext* context,
                                                    const v1::TransferRequest* request,
                                                    v1::TransferResponse* response) {
  const Clock::time_point started = Clock::now();
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  CallStarted();
  metrics_->Received(request->ByteSizeLong());
  const std::string mesh =
      absl::StrCat(ShortId(request->source_mesh_id()), " -> ", ShortId(request->target_mesh_id()));
  auto finish = [this, reactor, context, response, started, mesh](const grpc::Status& status) {
    FinishUnary(*this, reactor, context, "Transfer", status,
                status.ok() ? response->ByteSizeLong() : 0, started, mesh);
  };
  // What needs no mesh is checked here, on gRPC's thread.
  auto check = [&]() -> grpc::Status {
    if (grpc::Status auth = Admit(context); !auth.ok()) return auth;
    if (request->source_positions().encoding() == v1::POSITION_ENCODING_QUANTIZED_DELTA ||
        request->source_positions().encoding() == v1::POSITION_ENCODING_QUANTIZED_LINEAR) {
      return InvalidRequest("Transfer takes raw or quantised key frames, not deltas",
                            "source_positions.encoding");
    }
    FrameOptions options;
    if (grpc::Status s =
            ToFrameOptions(request->options(), options_.max_refine_iterations, &options);
        !s.ok()) {
      return s;
    }
    if (request->options().output() == v1::FRAME_OUTPUT_PART_TRANSFORMS) {
      return InvalidRequest(
          "options.output FRAME_OUTPUT_PART_TRANSFORMS is for StreamTransfer (its skin is sent "
          "once per stream); Transfer answers with vertices",
          "options.output");
    }
    return CheckPair(request->source_mesh_id(), request->target_mesh_id());
  };
  if (grpc::Status s = check(); !s.ok()) {
    finish(s);
    return reactor;
  }
  AcquireMeshes(
      *this, {request->source_mesh_id(), request->target_mesh_id()},
      [context] { return context->IsCancelled(); },
      [this, request, response, finish](const grpc::Status& status,
                                        std::vector<PreparedHandle> meshes) {
        if (!status.ok()) return finish(status);
        const Clock::time_point queued = Clock::now();
        auto task = [this, request, response, finish, queued, source = std::move(meshes[0]),
                     target = std::move(meshes[1])]() mutable {
          const double queue_seconds = Since(queued);
          metrics_->Queue(queue_seconds);
          auto run = [&]() -> grpc::Status {
            const bool quantized =
                request->source_positions().encoding() != v1::POSITION_ENCODING_RAW_FLOAT32;
            TransferSetup setup;
            if (grpc::Status s =
                    SetUpTransfer(*this, *target, request->options(), request->source_box(),
                                  request->source_coding(), /*source_box_required=*/quantized,
                                  /*stream=*/false, &setup, response->mutable_target_box(),
                                  response->mutable_target_coding());
                !s.ok()) {
              return s;
            }
            return RunFrame(*this, *source, *target, setup, request->source_positions(), 0,
                            queue_seconds,
                            {.positions = response->mutable_target_positions(),
                             .timings = response->mutable_timings()});
          };
          metrics_->FramesInFlight(1);
          const grpc::Status result = run();
          metrics_->FramesInFlight(-1);
          // Unpinned before the answer: a client that saw it may find the meshes evictable.
          source.reset();
          target.reset();
          finish(result);
        };
        if (!pool_->TrySubmit(std::move(task))) finish(QueueFull(0));
      });
  return reactor;
}

grpc::ServerBidiReactor<v1::StreamTransferRequest, v1::StreamTransferResponse>*
RetargetService::StreamTransfer(grpc::CallbackServerContext* context) {
  return new StreamReactor(this, context);
}

grpc::ServerUnaryReactor* RetargetService::GetSkinning(grpc::CallbackServerContext* context,
                                                       const v1::GetSkinningRequest* request,
                                                       v1::GetSkinningResponse* response) {
  const Clock::time_point started = Clock::now();
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  CallStarted();
  metrics_->Received(request->ByteSizeLong());
  const std::string mesh = ShortId(request->mesh_id());
  auto finish = [this, reactor, context, response, started, mesh](const grpc::Status& status) {
    FinishUnary(*this, reactor, context, "GetSkinning", status,
                status.ok() ? response->ByteSizeLong() : 0, started, mesh);
  };
  grpc::Status status = Admit(context);
  if (status.ok()) status = CheckMeshId(request->mesh_id(), "mesh_id");
  if (!status.ok()) {
    finish(status);
    return reactor;
  }
  AcquireMeshes(
      *this, {request->mesh_id()}, [context] { return context->IsCancelled(); },
      [this, response, finish](const grpc::Status& status, std::vector<PreparedHandle> meshes) {
        if (!status.ok()) return finish(status);
        // Copying the weights is O(vertices): a frame worker's job, not gRPC's thread's.
        auto task = [response, finish, mesh = std::move(meshes[0])]() mutable {
          const SparseWeights& w = mesh->weights;
          response->set_vertex_count(static_cast<uint32_t>(w.num_vertices()));
          response->set_num_parts(static_cast<uint32_t>(w.num_parts));
          response->set_top_k(static_cast<uint32_t>(w.influences()));
          response->mutable_part_ids()->Reserve(static_cast<int>(w.parts.size()));
          response->mutable_weights()->Reserve(static_cast<int>(w.weights.size()));
          for (Eigen::Index i = 0; i < w.parts.rows(); ++i) {
            for (Eigen::Index j = 0; j < w.parts.cols(); ++j) {
              response->add_part_ids(static_cast<uint32_t>(w.parts(i, j)));
              response->add_weights(w.weights(i, j));
            }
          }
          for (int32_t part : mesh->PartIds())
            response->add_dominant_part(static_cast<uint32_t>(part));
          mesh.reset();  // unpinned before the answer
          finish(grpc::Status::OK);
        };
        if (!pool_->TrySubmit(std::move(task))) finish(QueueFull(0));
      });
  return reactor;
}

grpc::ServerUnaryReactor* RetargetService::GetModelInfo(grpc::CallbackServerContext* context,
                                                        const v1::GetModelInfoRequest* request,
                                                        v1::ModelInfo* response) {
  const Clock::time_point started = Clock::now();
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  CallStarted();
  metrics_->Received(request->ByteSizeLong());
  grpc::Status status = Admit(context);
  if (status.ok()) *response = model_info_;
  FinishUnary(*this, reactor, context, "GetModelInfo", status, response->ByteSizeLong(), started);
  return reactor;
}

}  // namespace rigless::server
