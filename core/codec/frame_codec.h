// The per-frame wire format of vertex positions (posed frames streamed to and
// from the server).
//
// Not Draco: a frame is only positions, its vertex order is the rest mesh's and
// must be kept exactly, and a stream of thousands of frames must code faster
// than it renders. Instead:
//
//   * Quantisation on a fixed box. Each coordinate becomes an integer level q
//     on a box both sides agree on once per stream (BoxAround(rest)), so a
//     frame carries no header beyond EncodedFrame's fields. Either
//       - by bits: q = round((x - min) / (max - min) * (2^bits - 1)), 2^bits
//         levels over each axis of the box; or
//       - by step (FrameCodecOptions.step > 0): q = round((x - min) / step),
//         the same step on every axis, levels 0..ceil((max - min) / step).
//         A step derived from an error bound (StepForMaxError) is what makes
//         frames small: the levels are as coarse as the bound allows and no
//         coarser, whatever the box's margin.
//     Decoded coordinates are within QuantizationStep(box, options) / 2 of the
//     input on every axis, plus the rounding of the result to float32 (half a
//     float ulp of the coordinate, which matters only at 24 bits or an
//     equally fine step).
//   * Temporal prediction. Frames after a key frame are coded as residuals
//     r = q - p to a prediction p from the previous frames' *quantised* values:
//     both sides hold the same integers, so errors never accumulate over a long
//     chain. Two predictors, chosen by the encoder per frame (the one with the
//     smaller sum of |r|) and announced in EncodedFrame.encoding:
//       - kQuantizedDelta:  p = q[f-1] (constant position);
//       - kQuantizedLinear: p = 2 q[f-1] - q[f-2] (constant velocity), which
//         roughly halves the residuals of smooth motion; jerky motion (a
//         direction reversal every frame) stays on delta, so it is never worse
//         than delta alone.
//   * Planar layout: all x, then all y, then all z. Neighbouring vertices of a
//     smoothly moving mesh move alike, so one axis' deltas are runs of similar
//     small numbers that deflate well.
//   * Zigzag LEB128 varints of each value (key frame) or residual (delta and
//     linear frames): 1 byte for |r| < 64, at most 4 bytes at 2^24 levels.
//   * Optional zlib deflate of the varint bytes, kept only when it shrinks them.
//   * Raw fallback. A frame with a coordinate outside the box (a pose that
//     leaves it) is sent as little-endian float32 xyz interleaved (12 bytes per
//     vertex, deflated too when that helps), so nothing is lost or clamped; the
//     next frame is a key frame again.
//
// The encoder and decoder of one stream must be created with the same box,
// `bits`, `step` and `max_vertices`; these are not in the frame. Everything else a
// decoder needs (encoding, deflated, vertex_count) travels in EncodedFrame.
//
// Thread safety: FrameEncoder and FrameDecoder hold the state of one stream
// (the previous two frames) and are not thread-safe; use one per stream, from one
// thread at a time. The free functions are pure.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

// The axis-aligned box coordinates are quantised on. Valid boxes (as checked by
// FrameEncoder/FrameDecoder::Create) are finite with min < max on every axis.
struct QuantizationBox {
  Eigen::Vector3f min;
  Eigen::Vector3f max;
};

// The bounding box of `rest`, grown on every side by `margin` times its largest
// extent (max over x, y, z of max - min). Growing every axis by the *largest*
// extent matters for thin axes: a T-posed character is shallow in z, yet its
// posed frames swing arms through z by about an arm's length. With the default
// 0.5 a posed frame of the same character fits unless it moves more than half
// its size away from the rest bounding box; one that does not fit is still
// sent, losslessly, as a raw frame.
// Returns an invalid box (one Create rejects) when `rest` is empty, has a
// non-finite coordinate, is a single point, or `margin` is negative or not
// finite.
QuantizationBox BoxAround(const Vertices& rest, float margin = 0.5f);

// The largest per-axis quantisation step, max over axes of
// (max - min) / (2^bits - 1): the decoded error on any axis is at most half of
// it (see the file comment). `bits` must be in 8..24 (not checked here).
double QuantizationStep(const QuantizationBox& box, int bits);

struct FrameCodecOptions;
// The step `options` quantise with on `box`: options.step when it is > 0, else
// QuantizationStep(box, options.bits). Half of it bounds the decoded error.
double QuantizationStep(const QuantizationBox& box, const FrameCodecOptions& options);

// The largest float32 step s (steps travel on the wire as float32, so this is
// a value both sides hold exactly) whose decoded coordinates in `box` are
// within `max_error` of the input: s / 2 plus half a float32 ulp of the box's
// largest |coordinate| (the rounding of the decoded value) <= max_error. 0 when
// there is none: max_error not finite and > 0, below that rounding, or the box
// not finite. Whether `box` can hold that many levels is Create's check.
float StepForMaxError(double max_error, const QuantizationBox& box);

struct FrameCodecOptions {
  // Bits per coordinate, 8..24. Default 16: on a 1.8 m character with the
  // default box margin (extent ≈ 3.6 m) the step is 0.055 mm, so the error is
  // ≤ 0.03 mm, far below what a render or a metric can see; delta+deflate
  // frames of a walking figure then take about 3 bytes per vertex
  // (frame_codec_test prints the sizes), a quarter of raw float32.
  int bits = 16;
  // When > 0: the quantisation step on every axis, in mesh units, instead of
  // `bits` (which is then ignored). Decoded coordinates are within step / 2 of
  // the input (plus float32 rounding); StepForMaxError(e, box) bounds the
  // error, rounding included, by e. The levels per axis, ceil((max - min) / step), must stay at
  // most 2^24 - 1 (Create rejects a finer step, naming the smallest allowed). Default 0: use
  // `bits`. A 1.8 m character's default box is about 3.6 m on its largest axis, so a step of 2e-4
  // of its height (error <= 1e-4 of it) gives 5,000 levels where 16 bits give 65,535.
  double step = 0;
  // Frames after the first are coded as residuals to a prediction from the
  // previous frame(s). Default true: about half the size of key frames for
  // animation. False makes every frame a key frame (each decodable on its own).
  bool delta = true;
  // With `delta`: the encoder may code a frame as a residual to the linear
  // extrapolation of the previous two (kQuantizedLinear) when that is smaller.
  // Default true. Encoder only: decoders accept linear frames regardless.
  bool linear = true;
  // zlib deflate on top of the varints (kept only where it is smaller).
  // Default true: it shrinks smooth delta frames by about 40% at zlib's
  // fastest level (under a millisecond per 4,500-vertex frame on one core).
  bool deflate = true;
  // Largest vertex_count accepted, 1..100,000,000 (bounded so the decoder's
  // inflate limit, 15 bytes per vertex, fits zlib's 32-bit counters). Default
  // 2,000,000: well above any character mesh rigless is used with, and the
  // bound on what a hostile frame can make a decoder allocate (~30 MB).
  int max_vertices = 2'000'000;
};

enum class FrameEncoding : int {
  kRawFloat32 = 0,      // little-endian float32, x y z interleaved per vertex
  kQuantized = 1,       // key frame: planar zigzag varints of q
  kQuantizedDelta = 2,  // planar zigzag varints of q - q of the previous frame
  // planar zigzag varints of q - (2 q[f-1] - q[f-2]), the two previous frames
  kQuantizedLinear = 3,
};

// One coded frame, as it goes on the wire (e.g. into a protobuf message).
struct EncodedFrame {
  FrameEncoding encoding = FrameEncoding::kRawFloat32;
  bool deflated = false;  // `bytes` is a zlib stream (RFC 1950) of the payload
  int vertex_count = 0;
  std::string bytes;
};

// Encodes the frames of one stream, in order. Movable (and copyable: a copy
// forks the stream state).
class FrameEncoder {
 public:
  // Errors: INVALID_ARGUMENT when the box is not finite or has max <= min on
  // some axis, or an option is out of range (the message names the field,
  // e.g. "FrameCodecOptions.bits is 30; allowed are 8..24"): bits outside
  // 8..24; a step that is negative or not finite, or so small that an axis of
  // the box would need more than 2^24 - 1 levels.
  static absl::StatusOr<FrameEncoder> Create(const QuantizationBox& box,
                                             const FrameCodecOptions& options = {});

  // Codes `v` (N×3). Success: a key frame (kQuantized) if this is the first
  // frame, the first after Reset() or after a raw frame, or N differs from the
  // previous frame's, or options.delta is false; otherwise kQuantizedDelta
  // against the previous frame, or kQuantizedLinear against the previous two
  // when there are two quantised frames of N vertices since the last key frame,
  // options.linear is set and the sum of |residual| is smaller than delta's.
  // kRawFloat32 if any coordinate is outside the box (then the next frame is a
  // key frame).
  // Errors (the encoder's state is then unchanged, as if not called):
  //   INVALID_ARGUMENT  N == 0 or N > options.max_vertices; a coordinate is NaN
  //                     or infinite (the message names the vertex and the axis).
  absl::StatusOr<EncodedFrame> Encode(const Vertices& v);

  // Forgets the previous frames: the next Encode returns a key frame. For a
  // receiver that (re)joins a stream, or after the decoder side was Reset.
  void Reset();

 private:
  FrameEncoder(const QuantizationBox& box, const FrameCodecOptions& options);

  QuantizationBox box_;
  FrameCodecOptions options_;
  // Planar quantised values of the previous frame (3·N); empty when the next
  // frame must be a key frame.
  std::vector<int32_t> previous_;
  // The frame before that; empty unless both are of the same chain (a linear
  // frame is possible).
  std::vector<int32_t> previous2_;
  std::vector<int32_t> current_;  // scratch, kept to reuse its allocation
};

// Decodes the frames of one stream, in the order they were encoded. Movable,
// not copyable. `frame` is untrusted: malformed input never crashes, and what
// Decode allocates is proportional to the stated vertex_count (≤ max_vertices),
// never to what compressed data inflates to: inflated data is capped at 15
// bytes per vertex.
class FrameDecoder {
 public:
  // Errors: as FrameEncoder::Create.
  static absl::StatusOr<FrameDecoder> Create(const QuantizationBox& box,
                                             const FrameCodecOptions& options = {});

  // Success: the N×3 positions (N = frame.vertex_count). A delta frame applies
  // to the previous successfully decoded frame, a linear frame to the previous
  // two.
  // Errors (INVALID_ARGUMENT, saying what and where; the decoder's state is
  // then unchanged, so the previous frames stay the references):
  //   vertex_count <= 0 or > max_vertices; unknown encoding;
  //   a delta frame with no previous quantised frame (none yet, after Reset or
  //   after a raw frame) or whose vertex_count differs from the previous one;
  //   a linear frame without two previous quantised frames since the last key
  //   frame (likewise), or whose vertex_count differs from theirs;
  //   bad zlib data, data after the zlib stream, or inflated data beyond
  //   15 · vertex_count bytes;
  //   payload too short or too long ("frame data ends after 1021 of 3072
  //   coordinates", "... bytes after the last of 3072 coordinates");
  //   a varint longer than 32 bits; a value (key) or reconstructed value
  //   (delta, linear) outside the axis' levels (0..2^bits-1, or
  //   0..ceil((max - min) / step)), naming the vertex and axis.
  // options.delta, options.linear and options.deflate do not restrict what is
  // accepted.
  absl::StatusOr<Vertices> Decode(const EncodedFrame& frame);

  // Forgets the previous frames (a delta or linear frame is then an error
  // until the next key frame).
  void Reset();

 private:
  FrameDecoder(const QuantizationBox& box, const FrameCodecOptions& options);

  QuantizationBox box_;
  FrameCodecOptions options_;
  std::vector<int32_t> previous_;   // planar q of the previous frame; empty if none
  std::vector<int32_t> previous2_;  // of the one before, same chain; empty if none
  std::vector<int32_t> current_;    // scratch
  // Inflate output, allocated uninitialised and reused across frames.
  std::unique_ptr<unsigned char[]> inflated_;
  size_t inflated_capacity_ = 0;
};

}  // namespace rigless
