// Conversions between rigless.v1 messages and core types, shared by the server and the
// client library so both sides read the wire the same way. Validation of untrusted
// fields happens here (the message names the field).
#pragma once

#include <grpcpp/support/status.h>

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "core/codec/frame_codec.h"
#include "rigless/v1/rigless.pb.h"

namespace rigless::wire {

// Errors: InvalidArgument naming `field` unless min and max have 3 finite values with
// min < max on every axis.
absl::StatusOr<QuantizationBox> BoxFromProto(const v1::QuantizationBox& box,
                                             std::string_view field);
void BoxToProto(const QuantizationBox& box, v1::QuantizationBox* out);

// bits 0 means the default (16). Errors: InvalidArgument naming `field` for bits
// outside 8..24.
absl::StatusOr<FrameCodecOptions> CodingFromProto(const v1::FrameCoding& coding,
                                                  std::string_view field);
void CodingToProto(const FrameCodecOptions& options, v1::FrameCoding* out);
// The coding a client gets when it sets none: 16 bits, delta, deflate.
v1::FrameCoding DefaultCoding();

// Errors: InvalidArgument for an unknown encoding value.
absl::StatusOr<EncodedFrame> FrameFromProto(const v1::EncodedPositions& positions);
void FrameToProto(const EncodedFrame& frame, v1::EncodedPositions* out);

// The rigless.v1.ErrorDetail a server error carries (grpc-status-details-bin); false if
// the status has none.
bool ErrorDetailOf(const grpc::Status& status, v1::ErrorDetail* detail);

}  // namespace rigless::wire
