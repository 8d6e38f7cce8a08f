// The per-frame wire format on untrusted bytes: FrameDecoder (core/codec/frame_codec.h) is
// what the server runs on every source frame of StreamTransfer and Transfer (RunFrame in
// server/service.cc) and the client on every result frame.
//
// Input layout (fuzz_util.h's FuzzReader, FrameOptionsByte):
//   u8   bits = 8 + (byte & 0x3f) % 17; byte & 0x40: options.linear = false; if
//        byte & 0x80, a f32 step follows (options.step)
//   6 x f32  box min xyz, max xyz (an invalid box must make Create fail)
//   then up to 16 frames until the input ends:
//     u8   bits 0-2: encoding (0 raw, 1 key, 2 delta, 3 linear, 4-7 an unknown value
//          4 + the next byte), bit 3: deflated, bit 4: Reset() the decoder first
//     u32  vertex_count (as int32: negative values included)
//     framed bytes (u32 length + data)
// The decoder's max_vertices is kFrameFuzzMaxVertices.
//
// Invariants checked beyond "no crash":
//   * with bits (no step), Create succeeds exactly for finite boxes with min < max;
//   * Decode success => a known encoding, vertex_count in 1..max_vertices, vertex_count x 3
//     finite positions; quantised frames within the box (up to float rounding);
//   * the decoded positions re-encode (FrameEncoder, same box and options, key frames)
//     and decode back within half a quantisation step (raw frames: exactly);
//   * the decoded frames, in order, also go through one stream encoder and decoder (delta
//     on, options.linear as the input says, Reset with the input's resets), which puts
//     valid delta and linear (second-order) frames through both sides: each frame comes
//     back within half a step, a stream's first frame (and the first after Reset or a raw
//     frame) is a key or raw frame, and without options.linear no frame is linear.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>

#include "core/codec/frame_codec.h"
#include "fuzz/fuzz_util.h"

namespace {

using rigless::EncodedFrame;
using rigless::FrameEncoding;
using rigless::QuantizationBox;
using rigless::Vertices;

bool ValidBox(const QuantizationBox& box) {
  for (int a = 0; a < 3; ++a) {
    if (!std::isfinite(box.min[a]) || !std::isfinite(box.max[a]) || !(box.min[a] < box.max[a]))
      return false;
  }
  return true;
}

void CheckReencode(const QuantizationBox& box, const rigless::FrameCodecOptions& options,
                   const Vertices& decoded) {
  rigless::FrameCodecOptions key = options;
  key.delta = false;
  absl::StatusOr<rigless::FrameEncoder> encoder = rigless::FrameEncoder::Create(box, key);
  absl::StatusOr<rigless::FrameDecoder> decoder = rigless::FrameDecoder::Create(box, key);
  FUZZ_CHECK(encoder.ok() && decoder.ok(), "codec Create failed on a box the decoder accepted");
  absl::StatusOr<EncodedFrame> encoded = encoder->Encode(decoded);
  FUZZ_CHECK(encoded.ok(), "re-encoding decoded positions failed: %s",
             std::string(encoded.status().message()).c_str());
  absl::StatusOr<Vertices> again = decoder->Decode(*encoded);
  FUZZ_CHECK(again.ok(), "decoding re-encoded positions failed: %s",
             std::string(again.status().message()).c_str());
  FUZZ_CHECK(again->rows() == decoded.rows(), "re-decoded %td rows, expected %td",
             static_cast<ptrdiff_t>(again->rows()), static_cast<ptrdiff_t>(decoded.rows()));
  const double step = rigless::QuantizationStep(box, options);
  for (Eigen::Index i = 0; i < decoded.rows(); ++i) {
    for (int a = 0; a < 3; ++a) {
      const double x = decoded(i, a);
      const double y = (*again)(i, a);
      const double tolerance = encoded->encoding == FrameEncoding::kRawFloat32
                                   ? 0.0
                                   : 0.5 * step * 1.001 + 4e-7 * std::abs(x);
      FUZZ_CHECK(std::abs(x - y) <= tolerance, "vertex %td axis %d: %.9g came back as %.9g",
                 static_cast<ptrdiff_t>(i), a, x, y);
    }
  }
}

// The re-encoding stream of every decoded frame (see the file comment).
class Restream {
 public:
  Restream(const QuantizationBox& box, const rigless::FrameCodecOptions& options)
      : options_(options) {
    rigless::FrameCodecOptions stream = options;
    stream.delta = true;
    absl::StatusOr<rigless::FrameEncoder> encoder = rigless::FrameEncoder::Create(box, stream);
    absl::StatusOr<rigless::FrameDecoder> decoder = rigless::FrameDecoder::Create(box, stream);
    FUZZ_CHECK(encoder.ok() && decoder.ok(), "stream codec Create failed on an accepted box");
    encoder_.emplace(*std::move(encoder));
    decoder_.emplace(*std::move(decoder));
    step_ = rigless::QuantizationStep(box, options);
  }

  void Reset() {
    encoder_->Reset();
    decoder_->Reset();
    key_expected_ = true;
  }

  void Add(const Vertices& v) {
    absl::StatusOr<EncodedFrame> encoded = encoder_->Encode(v);
    FUZZ_CHECK(encoded.ok(), "stream encoding of decoded positions failed: %s",
               std::string(encoded.status().message()).c_str());
    const FrameEncoding e = encoded->encoding;
    if (key_expected_) {
      FUZZ_CHECK(e == FrameEncoding::kQuantized || e == FrameEncoding::kRawFloat32,
                 "a stream's first frame (or the first after Reset or a raw frame) is %d",
                 static_cast<int>(e));
    }
    FUZZ_CHECK(options_.linear || e != FrameEncoding::kQuantizedLinear,
               "a linear frame without options.linear");
    key_expected_ = e == FrameEncoding::kRawFloat32;
    absl::StatusOr<Vertices> again = decoder_->Decode(*encoded);
    FUZZ_CHECK(again.ok(), "decoding the stream's frame (encoding %d) failed: %s",
               static_cast<int>(e), std::string(again.status().message()).c_str());
    FUZZ_CHECK(again->rows() == v.rows(), "stream frame: %td rows, expected %td",
               static_cast<ptrdiff_t>(again->rows()), static_cast<ptrdiff_t>(v.rows()));
    for (Eigen::Index i = 0; i < v.rows(); ++i) {
      for (int a = 0; a < 3; ++a) {
        const double x = v(i, a);
        const double y = (*again)(i, a);
        const double tolerance =
            e == FrameEncoding::kRawFloat32 ? 0.0 : 0.5 * step_ * 1.001 + 4e-7 * std::abs(x);
        FUZZ_CHECK(std::abs(x - y) <= tolerance,
                   "stream frame (encoding %d) vertex %td axis %d: %.9g came back as %.9g",
                   static_cast<int>(e), static_cast<ptrdiff_t>(i), a, x, y);
      }
    }
  }

 private:
  rigless::FrameCodecOptions options_;
  std::optional<rigless::FrameEncoder> encoder_;
  std::optional<rigless::FrameDecoder> decoder_;
  double step_ = 0;
  bool key_expected_ = true;
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  rigless::fuzz::FuzzReader in(data, size);
  rigless::FrameCodecOptions options;
  const uint8_t first = in.U8();
  options.bits = 8 + (first & 0x3f) % 17;
  options.linear = (first & 0x40) == 0;
  if (first & 0x80) options.step = in.F32();
  options.max_vertices = rigless::fuzz::kFrameFuzzMaxVertices;
  QuantizationBox box;
  for (int a = 0; a < 3; ++a) box.min[a] = in.F32();
  for (int a = 0; a < 3; ++a) box.max[a] = in.F32();
  absl::StatusOr<rigless::FrameDecoder> decoder = rigless::FrameDecoder::Create(box, options);
  if (options.step == 0) {
    FUZZ_CHECK(decoder.ok() == ValidBox(box), "FrameDecoder::Create %s a box that is %s",
               decoder.ok() ? "accepted" : "rejected", ValidBox(box) ? "valid" : "invalid");
  }
  if (!decoder.ok()) return 0;
  FUZZ_CHECK(ValidBox(box), "FrameDecoder::Create accepted an invalid box");

  Restream restream(box, options);
  // A few frames per input suffice to reach every delta/linear/reset state.
  for (int frames = 0; frames < 16 && !in.empty(); ++frames) {
    const uint8_t flags = in.U8();
    EncodedFrame frame;
    const int encoding = flags & 7;
    const bool known = encoding <= 3;
    frame.encoding = static_cast<FrameEncoding>(known ? encoding : 4 + in.U8());
    frame.deflated = (flags & 8) != 0;
    frame.vertex_count = static_cast<int>(in.U32());
    frame.bytes = std::string(in.Framed());
    if (flags & 16) {
      decoder->Reset();
      restream.Reset();
    }

    absl::StatusOr<Vertices> decoded = decoder->Decode(frame);
    if (!decoded.ok()) continue;
    FUZZ_CHECK(known, "decoded a frame of unknown encoding %d", static_cast<int>(frame.encoding));
    FUZZ_CHECK(frame.vertex_count >= 1 && frame.vertex_count <= options.max_vertices,
               "decoded a frame of %d vertices", frame.vertex_count);
    FUZZ_CHECK(decoded->rows() == frame.vertex_count, "decoded %td rows for %d vertices",
               static_cast<ptrdiff_t>(decoded->rows()), frame.vertex_count);
    FUZZ_CHECK(decoded->allFinite(), "decoded a non-finite coordinate");
    if (frame.encoding != FrameEncoding::kRawFloat32) {
      for (int a = 0; a < 3; ++a) {
        const float slack = 1e-5f * (std::abs(box.min[a]) + std::abs(box.max[a]));
        FUZZ_CHECK(decoded->col(a).minCoeff() >= box.min[a] - slack &&
                       decoded->col(a).maxCoeff() <= box.max[a] + slack,
                   "quantised axis %d decoded outside the box", a);
      }
    }
    CheckReencode(box, options, *decoded);
    restream.Add(*decoded);
  }
  return 0;
}
