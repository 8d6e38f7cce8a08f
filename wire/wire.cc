#include "wire/wire.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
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

// ---------------------------------------------------------------------------------------
// The transforms stream

namespace {

constexpr int kMaxSkinParts = 255;  // part ids travel as one byte each

// Little-endian float32 arrays (every platform rigless builds on is little-endian).
void PutFloats(const float* values, size_t count, std::string* out) {
  out->resize(count * sizeof(float));
  std::memcpy(out->data(), values, out->size());
}

absl::Status GetFloats(const std::string& bytes, size_t count, const char* field, float* out) {
  if (bytes.size() != count * sizeof(float)) {
    return absl::InvalidArgumentError(absl::StrCat("PartSkin.", field, " has ", bytes.size(),
                                                   " bytes; ", count, " float32 need ",
                                                   count * sizeof(float)));
  }
  std::memcpy(out, bytes.data(), bytes.size());
  for (size_t i = 0; i < count; ++i) {
    if (!std::isfinite(out[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("PartSkin.", field, " value ", i, " is not finite"));
    }
  }
  return absl::OkStatus();
}

// A level of `value` in steps of `step`, if it fits an int32.
bool Level(double value, double step, int32_t* out) {
  const double level = std::round(value / step);
  if (!(std::abs(level) <= std::numeric_limits<int32_t>::max())) return false;
  *out = static_cast<int32_t>(level);
  return true;
}

}  // namespace

absl::StatusOr<Vertices> TargetSkin::Pose(const PartTransforms& transforms) const {
  Vertices out;
  RIGLESS_RETURN_IF_ERROR(
      LbsTopK(rest, weights, centres, transforms, &out, Denormalizing(centre, scale)));
  return out;
}

PartTransforms TargetSkin::InAssetUnits(const PartTransforms& transforms,
                                        const PartCentres& about) const {
  // Part k maps x to R (x − C') + C' + t' in asset units, with C' = centre + scale · C_k and
  // t' = scale · t_k; about J = about_k that is R (x − J) + J + [R (J − C') + C' − J + t'].
  PartTransforms out = transforms;
  for (int k = 0; k < transforms.num_parts(); ++k) {
    const Eigen::Vector3f c = centre + scale * centres.row(k).transpose();
    const Eigen::Vector3f j = about.row(k).transpose();
    out.translations[k] =
        transforms.rotations[k] * (j - c) + c - j + scale * transforms.translations[k];
  }
  return out;
}

absl::Status SkinToProto(const TargetSkin& skin, v1::PartSkin* out) {
  const int n = skin.weights.num_vertices(), k = skin.weights.influences();
  if (skin.weights.num_parts > kMaxSkinParts) {
    return absl::InvalidArgumentError(absl::StrCat("a PartSkin holds at most ", kMaxSkinParts,
                                                   " parts; this skin has ",
                                                   skin.weights.num_parts));
  }
  out->Clear();
  out->set_vertex_count(static_cast<uint32_t>(n));
  out->set_num_parts(static_cast<uint32_t>(skin.weights.num_parts));
  out->set_influences(static_cast<uint32_t>(k));
  PutFloats(skin.rest.data(), static_cast<size_t>(skin.rest.size()), out->mutable_rest_positions());
  std::string* ids = out->mutable_part_ids();
  ids->resize(static_cast<size_t>(n) * k);
  for (Eigen::Index i = 0; i < skin.weights.parts.size(); ++i) {
    (*ids)[static_cast<size_t>(i)] = static_cast<char>(skin.weights.parts.data()[i]);
  }
  PutFloats(skin.weights.weights.data(), static_cast<size_t>(skin.weights.weights.size()),
            out->mutable_weights());
  for (Eigen::Index i = 0; i < skin.centres.size(); ++i) {
    out->add_part_centres(skin.centres.data()[i]);
  }
  for (int axis = 0; axis < 3; ++axis) out->add_centre(skin.centre[axis]);
  out->set_scale(skin.scale);
  return absl::OkStatus();
}

absl::StatusOr<TargetSkin> SkinFromProto(const v1::PartSkin& skin, int vertex_count) {
  const auto invalid = [](auto&&... parts) {
    return absl::InvalidArgumentError(absl::StrCat("PartSkin.", parts...));
  };
  if (skin.vertex_count() != static_cast<uint32_t>(vertex_count)) {
    return invalid("vertex_count is ", skin.vertex_count(), "; the target has ", vertex_count);
  }
  if (skin.influences() < 1 || skin.influences() > static_cast<uint32_t>(kMaxInfluences)) {
    return invalid("influences is ", skin.influences(), "; allowed are 1..", kMaxInfluences);
  }
  if (skin.num_parts() < 1 || skin.num_parts() > static_cast<uint32_t>(kMaxSkinParts)) {
    return invalid("num_parts is ", skin.num_parts(), "; allowed are 1..", kMaxSkinParts);
  }
  const int n = vertex_count, k = static_cast<int>(skin.influences()),
            parts = static_cast<int>(skin.num_parts());
  TargetSkin out;
  out.rest.resize(n, 3);
  RIGLESS_RETURN_IF_ERROR(GetFloats(skin.rest_positions(), static_cast<size_t>(n) * 3,
                                    "rest_positions", out.rest.data()));
  if (skin.part_ids().size() != static_cast<size_t>(n) * k) {
    return invalid("part_ids has ", skin.part_ids().size(), " bytes; ", n, " vertices × ", k,
                   " influences need ", static_cast<size_t>(n) * k);
  }
  out.weights.num_parts = parts;
  out.weights.parts.resize(n, k);
  for (size_t i = 0; i < skin.part_ids().size(); ++i) {
    const int id = static_cast<unsigned char>(skin.part_ids()[i]);
    if (id >= parts) {
      return invalid("part_ids of vertex ", i / k, " names part ", id, "; the skin has ", parts);
    }
    out.weights.parts.data()[i] = id;
  }
  out.weights.weights.resize(n, k);
  RIGLESS_RETURN_IF_ERROR(
      GetFloats(skin.weights(), static_cast<size_t>(n) * k, "weights", out.weights.weights.data()));
  if (skin.part_centres_size() != 3 * parts) {
    return invalid("part_centres has ", skin.part_centres_size(), " values; ", parts,
                   " parts need ", 3 * parts);
  }
  out.centres.resize(parts, 3);
  for (int i = 0; i < 3 * parts; ++i) {
    out.centres.data()[i] = skin.part_centres(i);
    if (!std::isfinite(skin.part_centres(i)))
      return invalid("part_centres value ", i, " is not finite");
  }
  if (skin.centre_size() != 3) return invalid("centre has ", skin.centre_size(), " values, not 3");
  for (int axis = 0; axis < 3; ++axis) {
    out.centre[axis] = skin.centre(axis);
    if (!std::isfinite(skin.centre(axis))) return invalid("centre is not finite");
  }
  if (!std::isfinite(skin.scale()) || !(skin.scale() > 0)) {
    return invalid("scale is ", skin.scale(), "; it must be finite and > 0");
  }
  out.scale = skin.scale();
  return out;
}

absl::StatusOr<v1::PartTransformCoding> PartTransformCodingFor(double max_error,
                                                               const TargetSkin& skin) {
  if (!std::isfinite(max_error) || !(max_error > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("the error bound of part transforms is ",
                                                   max_error, "; it must be finite and > 0"));
  }
  // In the normalised frame, where the transforms act.
  const double bound = max_error / skin.scale;
  // The largest distance of a vertex from the centre of a part it follows: a rotation error
  // of θ moves no vertex further than θ times it.
  double reach = 0;
  for (int i = 0; i < skin.weights.num_vertices(); ++i) {
    for (int j = 0; j < skin.weights.influences(); ++j) {
      if (skin.weights.weights(i, j) == 0) continue;
      const int part = skin.weights.parts(i, j);
      reach =
          std::max(reach, static_cast<double>((skin.rest.row(i) - skin.centres.row(part)).norm()));
    }
  }
  // Half the bound for the translations: each component is within step / 2 of its level.
  const double translation_step = bound;
  // Half for the rotations. Components within s / 2 of their levels move a unit quaternion by
  // at most s (four of them), which turns its rotation by at most 2·asin(s); that times the
  // reach is at most bound / 2 for s = sin(bound / (4 · reach)).
  const double rotation_step = std::sin(std::min(bound / (4 * std::max(reach, 1e-6)), 0.25));
  if (!(rotation_step * std::numeric_limits<int32_t>::max() > 2) ||
      !(translation_step > std::numeric_limits<float>::min())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "an error bound of ", max_error, " is too fine for part transforms on this target"));
  }
  v1::PartTransformCoding coding;
  coding.set_translation_step(static_cast<float>(translation_step));
  coding.set_rotation_step(static_cast<float>(rotation_step));
  return coding;
}

absl::Status PartTransformsToProto(const PartTransforms& transforms,
                                   const v1::PartTransformCoding& coding,
                                   v1::QuantizedPartTransforms* out) {
  out->Clear();
  const PartTransformVectors vectors = EncodePartTransforms(transforms);  // [t, q_wxyz]
  out->mutable_translations()->Reserve(3 * transforms.num_parts());
  out->mutable_rotations()->Reserve(4 * transforms.num_parts());
  for (int k = 0; k < transforms.num_parts(); ++k) {
    for (int c = 0; c < 7; ++c) {
      int32_t level = 0;
      const bool translation = c < 3;
      if (!Level(vectors(k, c), translation ? coding.translation_step() : coding.rotation_step(),
                 &level)) {
        return absl::InvalidArgumentError(absl::StrCat(
            "part ", k, ": ", translation ? "translation" : "rotation", " component ", c % 4, " (",
            vectors(k, c), ") is not finite or beyond the coding's 32-bit levels"));
      }
      if (translation) {
        out->add_translations(level);
      } else {
        out->add_rotations(level);
      }
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<PartTransforms> PartTransformsFromProto(const v1::QuantizedPartTransforms& frame,
                                                       const v1::PartTransformCoding& coding,
                                                       int num_parts) {
  const double t_step = coding.translation_step(), q_step = coding.rotation_step();
  if (!std::isfinite(t_step) || !(t_step > 0) || !std::isfinite(q_step) || !(q_step > 0)) {
    return absl::InvalidArgumentError(absl::StrCat("PartTransformCoding steps are ", t_step,
                                                   " and ", q_step,
                                                   "; both must be finite and > 0"));
  }
  if (frame.translations_size() != 3 * num_parts || frame.rotations_size() != 4 * num_parts) {
    return absl::InvalidArgumentError(
        absl::StrCat("part_transforms has ", frame.translations_size(), " translation and ",
                     frame.rotations_size(), " rotation levels; ", num_parts, " parts need ",
                     3 * num_parts, " and ", 4 * num_parts));
  }
  PartTransformVectors vectors(num_parts, 7);
  for (int k = 0; k < num_parts; ++k) {
    for (int c = 0; c < 3; ++c)
      vectors(k, c) = static_cast<float>(frame.translations(3 * k + c) * t_step);
    for (int c = 0; c < 4; ++c)
      vectors(k, 3 + c) = static_cast<float>(frame.rotations(4 * k + c) * q_step);
  }
  return DecodePartTransforms(vectors);  // normalises each quaternion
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
