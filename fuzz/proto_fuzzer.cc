// The rigless.v1 requests the server accepts, from untrusted bytes: a gRPC message is
// parsed by protobuf, then the server validates and converts it with wire/ (BoxFromProto,
// CodingFromProto, FrameFromProto), content ids (IsSha256Hex, Sha256Hex), the codecs
// (FrameDecoder, and MakeTargetEncoder's ResolveCoding + FrameEncoder::Create on a stand-in
// target mesh) and, for uploads, DecodeDraco + ValidateMesh. The
// fuzzer replays the order of checks of server/service.cc's UploadMesh, Transfer and
// StreamTransfer handlers without the gRPC transport and the mesh cache (ids are only
// checked for form; a stream's "source mesh" has the vertex count of its first frame).
//
// Input: the first byte picks the RPC (ProtoKind, byte % 3), then framed messages
// (fuzz_util.h: u32 length + bytes), each one serialized request of that RPC
// (StreamTransferRequest, UploadMeshRequest or TransferRequest), in call order.
//
// Invariants checked beyond "no crash":
//   * a parsed message re-serializes to bytes that parse to the same message;
//   * wire/ and the codecs agree: a box BoxFromProto accepts and a bits coding (no step)
//     CodingFromProto accepts make FrameDecoder::Create succeed; an output coding
//     ResolveCoding accepts makes FrameEncoder::Create succeed or, only with a step too fine
//     for the target's box, fail with INVALID_ARGUMENT (the server's answer, not a bug);
//     the target coding the server reports back parses and decodes on the client;
//   * options the server's range checks accept make PartTransformFilter::Create succeed;
//   * FrameFromProto + FrameToProto round-trip the fields;
//   * a decoded frame has vertex_count x 3 finite positions;
//   * the coordinate bound the server then applies to a frame (ValidateFrame, as
//     Retargeter::Transfer does, raw and quantised frames alike) accepts a decoded frame
//     exactly when every coordinate is within ±MeshLimits::max_abs_coordinate, and a
//     refusal is INVALID_ARGUMENT naming the frame and a vertex;
//   * an upload whose bytes hash to its id and decode passes ValidateMesh only with every
//     index in range.
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "core/codec/content_hash.h"
#include "core/codec/draco_codec.h"
#include "core/codec/frame_codec.h"
#include "core/geometry/validate.h"
#include "core/retarget/temporal_filter.h"
#include "fuzz/fuzz_util.h"
#include "rigless/v1/rigless.pb.h"
#include "wire/wire.h"

namespace {

namespace v1 = rigless::v1;
namespace wire = rigless::wire;
using rigless::fuzz::FuzzReader;

// server/service.h's defaults.
constexpr uint32_t kMaxRefineIterations = 50;
constexpr uint64_t kMaxFramesPerStream = 1'000'000;
constexpr uint64_t kMaxUploadBytes = uint64_t{64} << 20;
constexpr size_t kMaxChunkBytes = size_t{1} << 20;
constexpr int kMaxMessages = 32;

template <typename Message>
bool Parse(std::string_view bytes, Message* out) {
  if (!out->ParseFromArray(bytes.data(), static_cast<int>(bytes.size()))) return false;
  const std::string again = out->SerializeAsString();
  Message reparsed;
  FUZZ_CHECK(reparsed.ParseFromString(again), "a parsed message does not re-parse");
  FUZZ_CHECK(reparsed.SerializeAsString() == again, "re-serialization is not stable");
  return true;
}

// The target mesh the fuzzer's requests are transferred to (the server looks it up in its
// cache): the corners of a 0.5 x 1.8 x 0.3 m box, a character's size.
const rigless::Vertices& StandInTarget() {
  static const rigless::Vertices* target = [] {
    auto* v = new rigless::Vertices(8, 3);
    for (int i = 0; i < 8; ++i) {
      v->row(i) << (i & 1 ? 0.25f : -0.25f), (i & 2 ? 1.8f : 0.0f), (i & 4 ? 0.15f : -0.15f);
    }
    return v;
  }();
  return *target;
}

// ToFrameOptions's checks, then the filter a stream builds from them.
bool TransferOptionsOk(const v1::TransferOptions& options) {
  if (options.refine_iterations() > kMaxRefineIterations) return false;
  if (!(options.temporal_smoothing() >= 0 && options.temporal_smoothing() <= 0.95f)) return false;
  if (options.temporal_smoothing() > 0) {
    absl::StatusOr<rigless::PartTransformFilter> filter =
        rigless::PartTransformFilter::Create({.smoothing = options.temporal_smoothing()});
    FUZZ_CHECK(filter.ok(), "smoothing %g passes the server's check but not the filter's: %s",
               options.temporal_smoothing(), std::string(filter.status().message()).c_str());
  }
  return true;
}

// MakeTargetEncoder (server/service.cc) on the stand-in target: the same wire/ calls
// (DefaultOutputCoding, ResolveCoding on MeshHeight and the target's box), then
// FrameEncoder::Create. A step wire/ accepted may still be too fine for the box: Create's
// INVALID_ARGUMENT is then the server's answer to the request, an expected error; with bits
// (no step) Create must succeed. What the server reports back (CodingToProto) must be a
// coding the client can decode the frames with.
bool TargetEncoderOk(const v1::TransferOptions& options, bool allow_delta) {
  const v1::FrameCoding requested =
      options.has_output_coding() ? options.output_coding() : wire::DefaultOutputCoding();
  const rigless::Vertices& target = StandInTarget();
  const rigless::QuantizationBox box = rigless::BoxAround(target);
  absl::StatusOr<rigless::FrameCodecOptions> coding =
      wire::ResolveCoding(requested, "options.output_coding", wire::MeshHeight(target), box);
  if (!coding.ok()) return false;
  if (!allow_delta) coding->delta = false;
  absl::StatusOr<rigless::FrameEncoder> encoder = rigless::FrameEncoder::Create(box, *coding);
  if (!encoder.ok()) {
    FUZZ_CHECK(coding->step > 0, "ResolveCoding gave bits %d that FrameEncoder rejects: %s",
               coding->bits, std::string(encoder.status().message()).c_str());
    FUZZ_CHECK(encoder.status().code() == absl::StatusCode::kInvalidArgument,
               "FrameEncoder::Create failed on step %g with a status other than "
               "INVALID_ARGUMENT: %s",
               coding->step, encoder.status().ToString().c_str());
    return false;
  }
  v1::FrameCoding reported;
  wire::CodingToProto(*coding, &reported);
  reported.set_max_error_of_height(requested.max_error_of_height());
  absl::StatusOr<rigless::FrameCodecOptions> client =
      wire::CodingFromProto(reported, "target_coding");
  FUZZ_CHECK(client.ok(), "the reported target coding does not parse: %s",
             std::string(client.status().message()).c_str());
  FUZZ_CHECK(client->bits == coding->bits && client->step == static_cast<float>(coding->step),
             "the reported target coding (bits %d, step %g) differs from the server's (%d, %g)",
             client->bits, client->step, coding->bits, coding->step);
  FUZZ_CHECK(rigless::FrameDecoder::Create(box, *client).ok(),
             "the client cannot decode with the reported target coding");
  return true;
}

// MakeSourceDecoder.
std::optional<rigless::FrameDecoder> SourceDecoder(const v1::QuantizationBox& box,
                                                   bool box_required,
                                                   const v1::FrameCoding& coding_proto) {
  absl::StatusOr<rigless::FrameCodecOptions> coding =
      wire::CodingFromProto(coding_proto, "source_coding");
  if (!coding.ok()) return std::nullopt;
  FUZZ_CHECK(coding->bits >= 8 && coding->bits <= 24, "CodingFromProto gave bits %d", coding->bits);
  rigless::QuantizationBox b{Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(1, 1, 1)};
  if (box_required || box.min_size() > 0) {
    absl::StatusOr<rigless::QuantizationBox> parsed = wire::BoxFromProto(box, "source_box");
    if (!parsed.ok()) return std::nullopt;
    b = *parsed;
  }
  absl::StatusOr<rigless::FrameDecoder> decoder = rigless::FrameDecoder::Create(b, *coding);
  // With a step, Create also checks the levels per axis, which depend on the box.
  FUZZ_CHECK(decoder.ok() || coding->step > 0,
             "a box and bits coding wire/ accepted fail FrameDecoder::Create: %s",
             std::string(decoder.status().message()).c_str());
  if (!decoder.ok()) return std::nullopt;
  return *std::move(decoder);
}

// RunFrame's decoding half. `source_vertices` stands for the source mesh's vertex count
// (0: take the frame's, capped as the fuzz build caps it).
bool DecodeFrame(const v1::EncodedPositions& positions, rigless::FrameDecoder& decoder,
                 int* source_vertices) {
  absl::StatusOr<rigless::EncodedFrame> frame = wire::FrameFromProto(positions);
  if (!frame.ok()) return false;
  v1::EncodedPositions back;
  wire::FrameToProto(*frame, &back);
  FUZZ_CHECK(back.encoding() == positions.encoding() && back.deflated() == positions.deflated() &&
                 back.vertex_count() == positions.vertex_count() && back.data() == positions.data(),
             "FrameToProto(FrameFromProto(x)) differs from x");
  if (*source_vertices == 0) {
    if (frame->vertex_count < 1 || frame->vertex_count > rigless::fuzz::kFrameFuzzMaxVertices)
      return false;
    *source_vertices = frame->vertex_count;
  }
  if (frame->vertex_count != *source_vertices) return false;
  absl::StatusOr<rigless::Vertices> posed = decoder.Decode(*frame);
  if (!posed.ok()) return false;
  FUZZ_CHECK(posed->rows() == frame->vertex_count && posed->allFinite(),
             "decoded frame: %td rows for %d vertices, or a non-finite value",
             static_cast<ptrdiff_t>(posed->rows()), frame->vertex_count);
  const rigless::MeshLimits limits;
  const absl::Status bounded = rigless::ValidateFrame("posed frame 3", *posed, limits);
  const bool within = posed->cwiseAbs().maxCoeff() <= limits.max_abs_coordinate;
  FUZZ_CHECK(bounded.ok() == within, "ValidateFrame %s a frame whose largest |coordinate| is %g",
             bounded.ok() ? "accepted" : "refused",
             static_cast<double>(posed->cwiseAbs().maxCoeff()));
  if (!bounded.ok()) {
    const std::string message(bounded.message());
    FUZZ_CHECK(absl::IsInvalidArgument(bounded) &&
                   message.find("posed frame 3: vertex ") != std::string::npos &&
                   message.find("max_abs_coordinate") != std::string::npos,
               "ValidateFrame's refusal does not name the frame, vertex and limit: %s",
               message.c_str());
    return false;  // the server ends the stream with that INVALID_FRAME
  }
  return true;
}

void StreamTransfer(FuzzReader& in) {
  v1::StreamTransferRequest request;
  if (!Parse(in.Framed(), &request) || !request.has_header()) return;
  const v1::StreamHeader& header = request.header();
  if (!TransferOptionsOk(header.options())) return;
  if (header.frame_count() > kMaxFramesPerStream) return;
  if (!rigless::IsSha256Hex(header.source_mesh_id()) ||
      !rigless::IsSha256Hex(header.target_mesh_id()))
    return;
  std::optional<rigless::FrameDecoder> decoder =
      SourceDecoder(header.source_box(), /*box_required=*/false, header.source_coding());
  if (!decoder) return;
  if (!TargetEncoderOk(header.options(), /*allow_delta=*/true)) return;
  uint64_t next = header.first_frame_index();
  int source_vertices = 0;
  for (int m = 1; m < kMaxMessages && !in.empty(); ++m) {
    if (!Parse(in.Framed(), &request) || !request.has_frame()) return;
    if (request.frame().index() != next) return;
    if (!DecodeFrame(request.frame().positions(), *decoder, &source_vertices)) return;
    ++next;
  }
}

void UploadMesh(FuzzReader& in) {
  v1::UploadMeshRequest request;
  if (!Parse(in.Framed(), &request) || !request.has_header()) return;
  const v1::UploadHeader header = request.header();
  if (!rigless::IsSha256Hex(header.mesh_id())) return;
  if (header.total_bytes() == 0 || header.total_bytes() > kMaxUploadBytes) return;
  std::string bytes;
  while (!in.empty()) {
    if (!Parse(in.Framed(), &request) || !request.has_chunk()) return;
    if (request.chunk().size() > kMaxChunkBytes) return;
    if (bytes.size() + request.chunk().size() > header.total_bytes()) return;
    bytes.append(request.chunk());
  }
  if (bytes.size() != header.total_bytes()) return;
  const std::string actual = rigless::Sha256Hex(bytes);
  FUZZ_CHECK(rigless::IsSha256Hex(actual), "Sha256Hex gave '%s'", actual.c_str());
  if (actual != header.mesh_id()) return;
  absl::StatusOr<rigless::Mesh> mesh = rigless::DecodeDraco(bytes);
  if (!mesh.ok()) return;
  if (!rigless::ValidateMesh("upload", *mesh).ok()) return;
  for (int f = 0; f < mesh->num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      FUZZ_CHECK(mesh->faces(f, c) >= 0 && mesh->faces(f, c) < mesh->num_vertices(),
                 "validated upload has face %d corner %d = %d", f, c, mesh->faces(f, c));
    }
  }
}

void Transfer(FuzzReader& in) {
  v1::TransferRequest request;
  if (!Parse(in.Framed(), &request)) return;
  if (request.source_positions().encoding() == v1::POSITION_ENCODING_QUANTIZED_DELTA) return;
  if (!TransferOptionsOk(request.options())) return;
  if (!rigless::IsSha256Hex(request.source_mesh_id()) ||
      !rigless::IsSha256Hex(request.target_mesh_id()))
    return;
  const bool quantized = request.source_positions().encoding() != v1::POSITION_ENCODING_RAW_FLOAT32;
  std::optional<rigless::FrameDecoder> decoder =
      SourceDecoder(request.source_box(), quantized, request.source_coding());
  if (!decoder) return;
  if (!TargetEncoderOk(request.options(), /*allow_delta=*/false)) return;
  int source_vertices = 0;
  DecodeFrame(request.source_positions(), *decoder, &source_vertices);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  FuzzReader in(data, size);
  switch (static_cast<rigless::fuzz::ProtoKind>(in.U8() % 3)) {
    case rigless::fuzz::ProtoKind::kStreamTransfer:
      StreamTransfer(in);
      break;
    case rigless::fuzz::ProtoKind::kUploadMesh:
      UploadMesh(in);
      break;
    case rigless::fuzz::ProtoKind::kTransfer:
      Transfer(in);
      break;
  }
  return 0;
}
