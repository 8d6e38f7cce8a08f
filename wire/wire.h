// Conversions between rigless.v1 messages and core types, shared by the server and the
// client library so both sides read the wire the same way. Validation of untrusted
// fields happens here (the message names the field).
#pragma once

#include <grpcpp/support/status.h>

#include <optional>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "core/codec/frame_codec.h"
#include "core/skinning/articulation.h"
#include "rigless/v1/rigless.pb.h"

namespace rigless::wire {

// Errors: InvalidArgument naming `field` unless min and max have 3 finite values with
// min < max on every axis.
absl::StatusOr<QuantizationBox> BoxFromProto(const v1::QuantizationBox& box,
                                             std::string_view field);
void BoxToProto(const QuantizationBox& box, v1::QuantizationBox* out);

// A coding as given (a source coding, or a resolved target coding): bits 0 means the
// default (16); step > 0 overrides bits. Errors: InvalidArgument naming `field` for bits
// outside 8..24; a step or max_error_of_height that is negative or not finite; or
// max_error_of_height > 0 with step 0 (a request only the server resolves, for its output:
// a source coding must carry the step it was quantised with). With step > 0,
// max_error_of_height is informational and ignored. Whether the step leaves at most
// 2^24 - 1 levels per axis depends on the box: FrameEncoder/FrameDecoder::Create check it.
absl::StatusOr<FrameCodecOptions> CodingFromProto(const v1::FrameCoding& coding,
                                                  std::string_view field);
// As CodingFromProto, but a max_error_of_height in (0, 0.1] with step 0 is resolved to
// step = StepForMaxError(max_error_of_height · height, box) (`height`: the rest mesh's Y
// extent, MeshHeight; `box`: the one the frames are quantised in), so decoded coordinates
// are within max_error_of_height · height of the input, float32 rounding included.
// Errors: also max_error_of_height outside (0, 0.1], and a height or box that leaves no
// positive step (a mesh flat in Y).
absl::StatusOr<FrameCodecOptions> ResolveCoding(const v1::FrameCoding& coding,
                                                std::string_view field, double height,
                                                const QuantizationBox& box);
// Writes bits, step, delta and deflate (max_error_of_height is left as it is).
void CodingToProto(const FrameCodecOptions& options, v1::FrameCoding* out);
// 16 bits, delta, deflate: the bits coding of FrameCodecOptions{} (what clients quantise
// their source frames with by default).
v1::FrameCoding DefaultCoding();
// What the server codes its output with when a request leaves output_coding unset:
// max_error_of_height kDefaultMaxErrorOfHeight (1e-4), delta, deflate; resolve it with
// ResolveCoding.
inline constexpr double kDefaultMaxErrorOfHeight = 1e-4;
v1::FrameCoding DefaultOutputCoding();
// The height max_error_of_height is a fraction of: the Y extent of `rest` (0 if empty).
double MeshHeight(const Vertices& rest);

// Errors: InvalidArgument for an unknown encoding value.
absl::StatusOr<EncodedFrame> FrameFromProto(const v1::EncodedPositions& positions);
void FrameToProto(const EncodedFrame& frame, v1::EncodedPositions* out);

// The transforms stream (TransferOptions.output = FRAME_OUTPUT_PART_TRANSFORMS,
// docs/service.md "Transforms stream"): the target's skin once, then K quantised part
// transforms per frame, which the client poses with the server's own LBS kernel.

// What poses a target from its part transforms: the inputs of the server's LBS
// (Retargeter::PoseTarget).
struct TargetSkin {
  Vertices rest;           // N×3, the target's rest in its normalised frame
  SparseWeights weights;   // top-k W on every vertex
  PartCentres centres;     // K×3, normalised frame
  Eigen::Vector3f centre;  // asset = centre + scale · normalised
  float scale = 1;

  // The target posed by `transforms` (K of them), in asset units: exactly what the server's
  // vertex stream codes. Errors: LbsTopK's (a transform count other than K).
  absl::StatusOr<Vertices> Pose(const PartTransforms& transforms) const;
  // The same K rigid maps in asset units about other centres (`about`, K×3, asset units):
  // LbsTopK(centre + scale · rest, weights, about, InAssetUnits(t, about)) is Pose(t), for the
  // joints of a skinned file placed where the writer wants them.
  PartTransforms InAssetUnits(const PartTransforms& transforms, const PartCentres& about) const;
};

// The skin as PartSkin (k ≤ 8 parts per vertex and K ≤ 255 parts fit its byte layout;
// more is an InvalidArgument).
absl::Status SkinToProto(const TargetSkin& skin, v1::PartSkin* out);
// Errors: InvalidArgument naming the PartSkin field that is inconsistent: a vertex count
// other than `vertex_count` (the stream's target), influences outside 1..8, no parts, an array
// of the wrong length, a part id ≥ K, a weight or coordinate that is not finite, a scale that
// is not finite and > 0.
absl::StatusOr<TargetSkin> SkinFromProto(const v1::PartSkin& skin, int vertex_count);

// The quantisation of part transforms that keeps every posed vertex of this skin within
// `max_error` (asset units, on every axis) of the exact pose: half of it for the
// translations (translation_step = max_error / scale), half for the rotations (the
// quaternion step that turns no vertex further than that about a part centre it follows,
// from the largest such distance). Errors: InvalidArgument for a max_error that is not
// finite and > 0, or so small that the levels would not fit 32 bits.
absl::StatusOr<v1::PartTransformCoding> PartTransformCodingFor(double max_error,
                                                               const TargetSkin& skin);
// Errors: InvalidArgument for a transform that is not finite or whose levels do not fit
// 32 bits (a translation beyond 2^31 steps).
absl::Status PartTransformsToProto(const PartTransforms& transforms,
                                   const v1::PartTransformCoding& coding,
                                   v1::QuantizedPartTransforms* out);
// Errors: InvalidArgument for a coding whose steps are not finite and > 0, or a frame
// without 3 translation and 4 rotation levels for each of the `num_parts` parts.
absl::StatusOr<PartTransforms> PartTransformsFromProto(const v1::QuantizedPartTransforms& frame,
                                                       const v1::PartTransformCoding& coding,
                                                       int num_parts);

// Errors on the wire, both directions. Every error the service returns carries, besides
// code and message, a google.rpc.Status in the `grpc-status-details-bin` trailer whose
// details hold one rigless.v1.ErrorDetail; clients decide on its reason and fields, never
// on the message text.

// ErrorDetail.reason values (rigless.proto documents each).
inline constexpr char kMeshNotFound[] = "MESH_NOT_FOUND";
inline constexpr char kHashMismatch[] = "HASH_MISMATCH";
inline constexpr char kInvalidMesh[] = "INVALID_MESH";
inline constexpr char kInvalidFrame[] = "INVALID_FRAME";
inline constexpr char kFrameOutOfOrder[] = "FRAME_OUT_OF_ORDER";
inline constexpr char kLimitExceeded[] = "LIMIT_EXCEEDED";
inline constexpr char kQueueFull[] = "QUEUE_FULL";
inline constexpr char kUnauthenticated[] = "UNAUTHENTICATED";
inline constexpr char kInvalidRequest[] = "INVALID_REQUEST";
inline constexpr char kShuttingDown[] = "SHUTTING_DOWN";
inline constexpr char kInternal[] = "INTERNAL";

// Server side: the status a handler answers with `detail` attached.
grpc::Status MakeError(grpc::StatusCode code, const std::string& message, v1::ErrorDetail detail);
// A core error as that status: the same code and message (absl and gRPC codes share their
// numbers).
grpc::Status ToGrpcStatus(const absl::Status& status, v1::ErrorDetail detail);

// Client side: a failed call as the library reports it: the same code, message
// "<what>: <server message>", and the server's ErrorDetail, when it sent one, as a payload
// under kErrorDetailTypeUrl (read back by the absl::Status overload of ErrorDetailOf).
inline constexpr char kErrorDetailTypeUrl[] = "type.googleapis.com/rigless.v1.ErrorDetail";
absl::Status FromGrpcStatus(const grpc::Status& status, absl::string_view what);
std::optional<v1::ErrorDetail> ErrorDetailOf(const absl::Status& status);
// The rigless.v1.ErrorDetail a server error carries; false if the status has none (an error
// of the transport or of a proxy).
bool ErrorDetailOf(const grpc::Status& status, v1::ErrorDetail* detail);

}  // namespace rigless::wire
