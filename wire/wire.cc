#include "wire/wire.h"

#include <cmath>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "google/rpc/status.pb.h"

namespace rigless::wire {

absl::StatusOr<QuantizationBox> BoxFromProto(const v1::QuantizationBox& box,
                                             std::string_view field) {
  if (box.min_size() != 3 || box.max_size() != 3) {
    return absl::InvalidArgumentError(absl::StrCat(std::string(field),
                                                   " needs 3 min and 3 max values, got ",
                                                   box.min_size(), " and ", box.max_size()));
  }
  QuantizationBox out;
  for (int axis = 0; axis < 3; ++axis) {
    out.min[axis] = box.min(axis);
    out.max[axis] = box.max(axis);
    if (!std::isfinite(out.min[axis]) || !std::isfinite(out.max[axis]) ||
        !(out.min[axis] < out.max[axis])) {
      return absl::InvalidArgumentError(absl::StrCat(
          std::string(field), " axis ", std::string(1, "xyz"[axis]), ": [", out.min[axis], ", ",
          out.max[axis], "] is not a finite range with min < max"));
    }
  }
  return out;
}

void BoxToProto(const QuantizationBox& box, v1::QuantizationBox* out) {
  out->clear_min();
  out->clear_max();
  for (int axis = 0; axis < 3; ++axis) {
    out->add_min(box.min[axis]);
    out->add_max(box.max[axis]);
  }
}

namespace {

constexpr double kMaxMaxErrorOfHeight = 0.1;

// CodingFromProto, with `height` > 0 to resolve max_error_of_height on `box` (0: reject it).
absl::StatusOr<FrameCodecOptions> Coding(const v1::FrameCoding& coding, std::string_view field,
                                         double height, const QuantizationBox* box) {
  const std::string f(field);
  FrameCodecOptions options;
  options.bits = coding.bits() == 0 ? 16 : static_cast<int>(coding.bits());
  if (options.bits < 8 || options.bits > 24) {
    return absl::InvalidArgumentError(
        absl::StrCat(f, ".bits is ", coding.bits(), "; it must be 8..24 (or 0 for 16)"));
  }
  if (!std::isfinite(coding.step()) || coding.step() < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        f, ".step is ", coding.step(), "; it must be finite and >= 0 (0: quantise by bits)"));
  }
  const float max_error = coding.max_error_of_height();
  if (!std::isfinite(max_error) || max_error < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(f, ".max_error_of_height is ", max_error, "; it must be finite and >= 0"));
  }
  options.step = coding.step();
  if (options.step == 0 && max_error > 0) {
    if (height <= 0 || box == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(
          f, ".max_error_of_height is ", max_error,
          " with step 0: only an output coding's error bound is resolved (by the server, on "
          "the target's height); a coding as given must carry the step its frames use"));
    }
    if (max_error > kMaxMaxErrorOfHeight) {
      return absl::InvalidArgumentError(absl::StrCat(f, ".max_error_of_height is ", max_error,
                                                     "; allowed are (0, ", kMaxMaxErrorOfHeight,
                                                     "] (or 0 for bits)"));
    }
    options.step = StepForMaxError(static_cast<double>(max_error) * height, *box);
    if (!(options.step > 0)) {
      return absl::InvalidArgumentError(absl::StrCat(f, ".max_error_of_height ", max_error,
                                                     " of a mesh height of ", height,
                                                     " leaves no positive step"));
    }
  }
  options.delta = coding.delta();
  options.deflate = coding.deflate();
  return options;
}

}  // namespace

absl::StatusOr<FrameCodecOptions> CodingFromProto(const v1::FrameCoding& coding,
                                                  std::string_view field) {
  return Coding(coding, field, /*height=*/0, /*box=*/nullptr);
}

absl::StatusOr<FrameCodecOptions> ResolveCoding(const v1::FrameCoding& coding,
                                                std::string_view field, double height,
                                                const QuantizationBox& box) {
  if (coding.step() == 0 && coding.max_error_of_height() > 0 && !(height > 0)) {
    return absl::InvalidArgumentError(absl::StrCat(
        std::string(field), ".max_error_of_height cannot be resolved: the mesh has height ", height,
        " (no extent in Y)"));
  }
  return Coding(coding, field, height, &box);
}

void CodingToProto(const FrameCodecOptions& options, v1::FrameCoding* out) {
  out->set_bits(static_cast<uint32_t>(options.bits));
  out->set_step(static_cast<float>(options.step));
  out->set_delta(options.delta);
  out->set_deflate(options.deflate);
}

v1::FrameCoding DefaultCoding() {
  v1::FrameCoding coding;
  CodingToProto(FrameCodecOptions{}, &coding);
  return coding;
}

v1::FrameCoding DefaultOutputCoding() {
  v1::FrameCoding coding = DefaultCoding();
  coding.set_max_error_of_height(static_cast<float>(kDefaultMaxErrorOfHeight));
  return coding;
}

double MeshHeight(const Vertices& rest) {
  if (rest.rows() == 0) return 0;
  return static_cast<double>(rest.col(1).maxCoeff()) - rest.col(1).minCoeff();
}

absl::StatusOr<EncodedFrame> FrameFromProto(const v1::EncodedPositions& positions) {
  EncodedFrame frame;
  switch (positions.encoding()) {
    case v1::POSITION_ENCODING_RAW_FLOAT32:
      frame.encoding = FrameEncoding::kRawFloat32;
      break;
    case v1::POSITION_ENCODING_QUANTIZED:
      frame.encoding = FrameEncoding::kQuantized;
      break;
    case v1::POSITION_ENCODING_QUANTIZED_DELTA:
      frame.encoding = FrameEncoding::kQuantizedDelta;
      break;
    case v1::POSITION_ENCODING_QUANTIZED_LINEAR:
      frame.encoding = FrameEncoding::kQuantizedLinear;
      break;
    default:
      return absl::InvalidArgumentError(absl::StrCat("positions.encoding ",
                                                     static_cast<int>(positions.encoding()),
                                                     " is not a known PositionEncoding"));
  }
  if (positions.vertex_count() > static_cast<uint32_t>(INT32_MAX)) {
    return absl::InvalidArgumentError(
        absl::StrCat("positions.vertex_count ", positions.vertex_count(), " is too large"));
  }
  frame.deflated = positions.deflated();
  frame.vertex_count = static_cast<int>(positions.vertex_count());
  frame.bytes = positions.data();
  return frame;
}

void FrameToProto(const EncodedFrame& frame, v1::EncodedPositions* out) {
  switch (frame.encoding) {
    case FrameEncoding::kRawFloat32:
      out->set_encoding(v1::POSITION_ENCODING_RAW_FLOAT32);
      break;
    case FrameEncoding::kQuantized:
      out->set_encoding(v1::POSITION_ENCODING_QUANTIZED);
      break;
    case FrameEncoding::kQuantizedDelta:
      out->set_encoding(v1::POSITION_ENCODING_QUANTIZED_DELTA);
      break;
    case FrameEncoding::kQuantizedLinear:
      out->set_encoding(v1::POSITION_ENCODING_QUANTIZED_LINEAR);
      break;
  }
  out->set_deflated(frame.deflated);
  out->set_vertex_count(static_cast<uint32_t>(frame.vertex_count));
  out->set_data(frame.bytes);
}

grpc::Status MakeError(grpc::StatusCode code, const std::string& message, v1::ErrorDetail detail) {
  google::rpc::Status rich;
  rich.set_code(static_cast<int>(code));
  rich.set_message(message);
  rich.add_details()->PackFrom(detail);
  return grpc::Status(code, message, rich.SerializeAsString());
}

grpc::Status ToGrpcStatus(const absl::Status& status, v1::ErrorDetail detail) {
  return MakeError(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()),
                   std::move(detail));
}

absl::Status FromGrpcStatus(const grpc::Status& status, absl::string_view what) {
  absl::Status out(static_cast<absl::StatusCode>(status.error_code()),
                   absl::StrCat(what, ": ", status.error_message()));
  v1::ErrorDetail detail;
  if (!out.ok() && ErrorDetailOf(status, &detail)) {
    out.SetPayload(kErrorDetailTypeUrl, absl::Cord(detail.SerializeAsString()));
  }
  return out;
}

std::optional<v1::ErrorDetail> ErrorDetailOf(const absl::Status& status) {
  const absl::optional<absl::Cord> payload = status.GetPayload(kErrorDetailTypeUrl);
  v1::ErrorDetail detail;
  if (!payload.has_value() || !detail.ParseFromString(std::string(*payload))) return std::nullopt;
  return detail;
}

bool ErrorDetailOf(const grpc::Status& status, v1::ErrorDetail* detail) {
  google::rpc::Status rich;
  if (status.error_details().empty() || !rich.ParseFromString(status.error_details())) return false;
  for (const google::protobuf::Any& any : rich.details()) {
    if (any.UnpackTo(detail)) return true;
  }
  return false;
}

}  // namespace rigless::wire
