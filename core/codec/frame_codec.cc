#include "core/codec/frame_codec.h"

#include <zlib.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "core/base/status_macros.h"

namespace rigless {
namespace {

constexpr int kMinBits = 8;
constexpr int kMaxBits = 24;
constexpr int kMaxMaxVertices = 100'000'000;
// Levels per axis of a step-quantised box: the same bound as 24 bits, so a
// linear residual (|r| <= 2 levels) zigzags into 26 bits, 4 varint bytes.
constexpr double kMaxStepLevels = (1 << 24) - 1;
// The decoder's bound on inflated bytes per coordinate. The encoder writes at
// most 4 (a zigzagged residual of at most 26 bits) and a raw frame 4 per coordinate, so 5
// leaves headroom for other writers while still capping what a zip bomb can
// make the decoder allocate.
constexpr size_t kMaxBytesPerCoordinate = 5;
// zlib level 1 (Z_BEST_SPEED): on the walking-figure frames of frame_codec_test
// it is 3% larger than the default level 6 and 5-10x faster to encode; the
// varints are short repeating patterns, which deeper match search barely
// improves on.
constexpr int kDeflateLevel = Z_BEST_SPEED;

constexpr const char* kAxisNames[3] = {"x", "y", "z"};

int32_t MaxLevel(int bits) { return static_cast<int32_t>((uint32_t{1} << bits) - 1); }

// Levels of a step-quantised axis of `extent`: 0..StepLevels(extent, step).
double StepLevels(double extent, double step) { return std::max(1.0, std::ceil(extent / step)); }

// How each axis maps to levels: q = round((x - lo) * scale), x = lo + q * step,
// q in 0..max, decoded values capped at hi.
struct AxisLevels {
  double lo[3], hi[3], scale[3], step[3];
  int32_t max[3];
};

// `box` and `options` as ValidateConfig accepted them.
AxisLevels LevelsOf(const QuantizationBox& box, const FrameCodecOptions& options) {
  AxisLevels l;
  for (int a = 0; a < 3; ++a) {
    const double extent = static_cast<double>(box.max[a]) - box.min[a];
    l.lo[a] = box.min[a];
    l.hi[a] = box.max[a];
    if (options.step > 0) {
      l.max[a] = static_cast<int32_t>(StepLevels(extent, options.step));
      l.scale[a] = 1 / options.step;
      l.step[a] = options.step;
    } else {
      l.max[a] = MaxLevel(options.bits);
      l.scale[a] = l.max[a] / extent;
      l.step[a] = extent / l.max[a];
    }
  }
  return l;
}

// "(2^16-1)" or "(levels of step 0.00036 on this axis)": why `max` is the top level.
std::string LevelsWhy(const FrameCodecOptions& options) {
  return options.step > 0 ? absl::StrFormat("(the levels of step %g on this axis)", options.step)
                          : absl::StrFormat("(2^%d-1)", options.bits);
}

uint32_t ZigZag(int32_t d) {
  return (static_cast<uint32_t>(d) << 1) ^ static_cast<uint32_t>(d >> 31);
}

int32_t UnZigZag(uint32_t z) { return static_cast<int32_t>((z >> 1) ^ (~(z & 1) + 1)); }

char* PutVarint(uint32_t value, char* out) {
  while (value >= 0x80) {
    *out++ = static_cast<char>(value | 0x80);
    value >>= 7;
  }
  *out++ = static_cast<char>(value);
  return out;
}

absl::Status ValidateConfig(const QuantizationBox& box, const FrameCodecOptions& options) {
  if (options.bits < kMinBits || options.bits > kMaxBits) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "FrameCodecOptions.bits is %d; allowed are %d..%d", options.bits, kMinBits, kMaxBits));
  }
  if (options.max_vertices < 1 || options.max_vertices > kMaxMaxVertices) {
    return absl::InvalidArgumentError(
        absl::StrFormat("FrameCodecOptions.max_vertices is %d; allowed are 1..%d",
                        options.max_vertices, kMaxMaxVertices));
  }
  if (!box.min.allFinite() || !box.max.allFinite()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "QuantizationBox is not finite: min (%g, %g, %g), max (%g, %g, %g) (BoxAround returns "
        "such a box for an empty or non-finite rest mesh or a bad margin)",
        box.min.x(), box.min.y(), box.min.z(), box.max.x(), box.max.y(), box.max.z()));
  }
  for (int a = 0; a < 3; ++a) {
    if (!(box.max[a] > box.min[a])) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "QuantizationBox.max.%s (%g) must be greater than QuantizationBox.min.%s (%g)",
          kAxisNames[a], box.max[a], kAxisNames[a], box.min[a]));
    }
  }
  if (!std::isfinite(options.step) || options.step < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "FrameCodecOptions.step is %g; it must be finite and >= 0 (0: quantise by bits)",
        options.step));
  }
  if (options.step > 0) {
    const Eigen::Vector3d extent = box.max.cast<double>() - box.min.cast<double>();
    int axis = 0;
    const double largest = extent.maxCoeff(&axis);
    if (!(StepLevels(largest, options.step) <= kMaxStepLevels)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "FrameCodecOptions.step is %g; on this box it must be at least %.9g (axis %s spans %g, "
          "and an axis has at most 2^24-1 = %d levels)",
          options.step, largest / kMaxStepLevels, kAxisNames[axis], largest,
          static_cast<int>(kMaxStepLevels)));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateVertexCount(int64_t n, int max_vertices, const char* what) {
  if (n <= 0 || n > max_vertices) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s has %d vertices; allowed are 1..%d (FrameCodecOptions.max_vertices)",
                        what, n, max_vertices));
  }
  return absl::OkStatus();
}

// Deflates `payload` and replaces it when that is smaller; returns whether it did.
// Only allocation can make zlib's deflate fail on in-memory input.
absl::StatusOr<bool> DeflateIfSmaller(std::string& payload) {
  z_stream zs{};
  if (deflateInit(&zs, kDeflateLevel) != Z_OK) {
    return absl::ResourceExhaustedError("zlib deflateInit failed (out of memory)");
  }
  std::string out(deflateBound(&zs, static_cast<uLong>(payload.size())), '\0');
  zs.next_in = reinterpret_cast<Bytef*>(payload.data());
  zs.avail_in = static_cast<uInt>(payload.size());
  zs.next_out = reinterpret_cast<Bytef*>(out.data());
  zs.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&zs, Z_FINISH);
  const size_t produced = out.size() - zs.avail_out;
  deflateEnd(&zs);
  if (rc != Z_STREAM_END) {
    return absl::InternalError(absl::StrFormat("zlib deflate failed (%d)", rc));
  }
  if (produced >= payload.size()) return false;
  out.resize(produced);
  payload = std::move(out);
  return true;
}

// Inflates the zlib stream `in` into buffer[0, limit); returns the byte count.
// `buffer` is grown (never shrunk) to `limit` bytes without initialising it:
// the limit, not the compressed size, bounds what a hostile frame can allocate.
absl::StatusOr<size_t> Inflate(std::string_view in, size_t limit,
                               std::unique_ptr<unsigned char[]>& buffer, size_t& capacity) {
  if (in.size() > std::numeric_limits<uInt>::max()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("deflated frame data is %d bytes; the limit is 4 GiB", in.size()));
  }
  if (capacity < limit) {
    buffer = std::make_unique_for_overwrite<unsigned char[]>(limit);
    capacity = limit;
  }
  z_stream zs{};
  if (inflateInit(&zs) != Z_OK) {
    return absl::ResourceExhaustedError("zlib inflateInit failed (out of memory)");
  }
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  zs.avail_in = static_cast<uInt>(in.size());
  zs.next_out = buffer.get();
  zs.avail_out = static_cast<uInt>(limit);
  const int rc = inflate(&zs, Z_FINISH);
  const size_t produced = limit - zs.avail_out;
  const size_t consumed = in.size() - zs.avail_in;
  const std::string zlib_message = zs.msg != nullptr ? zs.msg : "no detail";
  inflateEnd(&zs);
  switch (rc) {
    case Z_STREAM_END:
      if (consumed != in.size()) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "deflated frame data has %d bytes after the end of the zlib stream (at byte %d of %d)",
            in.size() - consumed, consumed, in.size()));
      }
      return produced;
    case Z_BUF_ERROR:
      // With Z_FINISH, zlib reports "could not finish" this way: either the
      // output limit was reached or the input ran out first.
      if (zs.avail_out == 0) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "deflated frame data inflates beyond the limit of %d bytes (%d per coordinate) after "
            "%d of %d compressed bytes",
            limit, kMaxBytesPerCoordinate, consumed, in.size()));
      }
      return absl::InvalidArgumentError(absl::StrFormat(
          "deflated frame data is truncated: the zlib stream does not end within its %d bytes "
          "(%d bytes inflated)",
          in.size(), produced));
    case Z_NEED_DICT:
      return absl::InvalidArgumentError(
          "deflated frame data is a zlib stream with a preset dictionary, which frames never use");
    case Z_MEM_ERROR:
      return absl::ResourceExhaustedError("zlib inflate ran out of memory");
    default:  // Z_DATA_ERROR, Z_STREAM_ERROR
      return absl::InvalidArgumentError(
          absl::StrFormat("deflated frame data is not valid zlib data (at compressed byte %d of "
                          "%d): %s",
                          consumed, in.size(), zlib_message));
  }
}

}  // namespace

QuantizationBox BoxAround(const Vertices& rest, float margin) {
  constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
  if (rest.rows() == 0 || !rest.allFinite() || !std::isfinite(margin) || margin < 0) {
    return {Eigen::Vector3f::Constant(kNaN), Eigen::Vector3f::Constant(kNaN)};
  }
  const Eigen::Vector3f lo = rest.colwise().minCoeff().transpose();
  const Eigen::Vector3f hi = rest.colwise().maxCoeff().transpose();
  const float grow = margin * (hi - lo).maxCoeff();
  return {lo.array() - grow, hi.array() + grow};
}

double QuantizationStep(const QuantizationBox& box, int bits) {
  const Eigen::Vector3d extent = box.max.cast<double>() - box.min.cast<double>();
  return extent.maxCoeff() / MaxLevel(bits);
}

double QuantizationStep(const QuantizationBox& box, const FrameCodecOptions& options) {
  return options.step > 0 ? options.step : QuantizationStep(box, options.bits);
}

float StepForMaxError(double max_error, const QuantizationBox& box) {
  if (!std::isfinite(max_error) || !(max_error > 0) || !box.min.allFinite() ||
      !box.max.allFinite()) {
    return 0;
  }
  // Decoded values lie in the box, so their float32 rounding is at most half
  // an ulp of its largest magnitude.
  const float magnitude = std::max(box.min.cwiseAbs().maxCoeff(), box.max.cwiseAbs().maxCoeff());
  const double half_ulp =
      0.5 *
      (static_cast<double>(std::nextafter(magnitude, std::numeric_limits<float>::infinity())) -
       magnitude);
  const double step = 2 * (max_error - half_ulp);
  if (!(step > 0)) return 0;
  if (step > std::numeric_limits<float>::max()) return std::numeric_limits<float>::max();
  float f = static_cast<float>(step);
  if (static_cast<double>(f) > step) f = std::nextafter(f, 0.0f);
  return f;
}

// ---------------------------------------------------------------------------
// FrameEncoder

FrameEncoder::FrameEncoder(const QuantizationBox& box, const FrameCodecOptions& options)
    : box_(box), options_(options) {}

absl::StatusOr<FrameEncoder> FrameEncoder::Create(const QuantizationBox& box,
                                                  const FrameCodecOptions& options) {
  RIGLESS_RETURN_IF_ERROR(ValidateConfig(box, options));
  return FrameEncoder(box, options);
}

void FrameEncoder::Reset() {
  previous_.clear();
  previous2_.clear();
}

absl::StatusOr<EncodedFrame> FrameEncoder::Encode(const Vertices& v) {
  RIGLESS_RETURN_IF_ERROR(ValidateVertexCount(v.rows(), options_.max_vertices, "frame to encode"));
  const int n = static_cast<int>(v.rows());
  const AxisLevels levels = LevelsOf(box_, options_);

  // One pass quantises into planar order and checks the box; the comparison
  // is written so that NaN fails it too, and only then is the slower
  // finiteness scan run (a NaN is an error, an escape only a raw frame).
  current_.resize(3 * static_cast<size_t>(n));
  bool in_box = true;
  const float* xyz = v.data();
  for (int i = 0; i < n; ++i) {
    for (int a = 0; a < 3; ++a) {
      const float x = xyz[3 * i + a];
      if (!(x >= box_.min[a] && x <= box_.max[a])) {
        in_box = false;
        continue;
      }
      // x >= min, so the +0.5 truncation is round-half-up; the clamp absorbs a
      // product a rounding error above the top level.
      const auto q = static_cast<int32_t>((x - levels.lo[a]) * levels.scale[a] + 0.5);
      current_[a * static_cast<size_t>(n) + i] = std::min(q, levels.max[a]);
    }
  }

  EncodedFrame frame;
  frame.vertex_count = n;
  if (!in_box) {
    for (int i = 0; i < n; ++i) {
      for (int a = 0; a < 3; ++a) {
        if (!std::isfinite(xyz[3 * i + a])) {
          return absl::InvalidArgumentError(
              absl::StrFormat("cannot encode frame: vertex %d has a non-finite %s coordinate (%g)",
                              i, kAxisNames[a], xyz[3 * i + a]));
        }
      }
    }
    frame.encoding = FrameEncoding::kRawFloat32;
    frame.bytes.resize(12 * static_cast<size_t>(n));
    if constexpr (std::endian::native == std::endian::little) {
      std::memcpy(frame.bytes.data(), xyz, frame.bytes.size());
    } else {
      for (size_t k = 0; k < 3 * static_cast<size_t>(n); ++k) {
        const auto bits = std::bit_cast<uint32_t>(xyz[k]);
        for (int b = 0; b < 4; ++b) frame.bytes[4 * k + b] = static_cast<char>(bits >> (8 * b));
      }
    }
  } else {
    const size_t count = current_.size();
    const bool delta = options_.delta && previous_.size() == count;
    bool linear = false;
    if (delta && options_.linear && previous2_.size() == count) {
      // The cheaper predictor by the sum of |residual|: a proxy for the varint
      // bytes, one pass for both.
      int64_t cost_delta = 0, cost_linear = 0;
      for (size_t k = 0; k < count; ++k) {
        const int64_t c = current_[k], p = previous_[k];
        cost_delta += std::abs(c - p);
        cost_linear += std::abs(c - 2 * p + previous2_[k]);
      }
      linear = cost_linear < cost_delta;
    }
    frame.encoding = linear  ? FrameEncoding::kQuantizedLinear
                     : delta ? FrameEncoding::kQuantizedDelta
                             : FrameEncoding::kQuantized;
    // Levels are < 2^24, so a residual is within ±2^25 (linear) and zigzags into
    // <= 26 bits: 4 varint bytes.
    frame.bytes.resize(4 * count);
    char* out = frame.bytes.data();
    if (linear) {
      for (size_t k = 0; k < count; ++k) {
        out = PutVarint(ZigZag(current_[k] - 2 * previous_[k] + previous2_[k]), out);
      }
    } else if (delta) {
      for (size_t k = 0; k < count; ++k) out = PutVarint(ZigZag(current_[k] - previous_[k]), out);
    } else {
      for (size_t k = 0; k < count; ++k) out = PutVarint(ZigZag(current_[k]), out);
    }
    frame.bytes.resize(out - frame.bytes.data());
  }
  if (options_.deflate) {
    RIGLESS_ASSIGN_OR_RETURN(frame.deflated, DeflateIfSmaller(frame.bytes));
  }

  // Commit the stream state only now that the frame is complete.
  if (frame.encoding == FrameEncoding::kRawFloat32 || !options_.delta) {
    previous_.clear();
    previous2_.clear();
  } else if (frame.encoding == FrameEncoding::kQuantized) {
    previous2_.clear();
    previous_.swap(current_);
  } else {
    previous2_.swap(previous_);
    previous_.swap(current_);
  }
  return frame;
}

// ---------------------------------------------------------------------------
// FrameDecoder

FrameDecoder::FrameDecoder(const QuantizationBox& box, const FrameCodecOptions& options)
    : box_(box), options_(options) {}

absl::StatusOr<FrameDecoder> FrameDecoder::Create(const QuantizationBox& box,
                                                  const FrameCodecOptions& options) {
  RIGLESS_RETURN_IF_ERROR(ValidateConfig(box, options));
  return FrameDecoder(box, options);
}

void FrameDecoder::Reset() {
  previous_.clear();
  previous2_.clear();
}

absl::StatusOr<Vertices> FrameDecoder::Decode(const EncodedFrame& frame) {
  RIGLESS_RETURN_IF_ERROR(ValidateVertexCount(frame.vertex_count, options_.max_vertices, "frame"));
  const int n = frame.vertex_count;
  const size_t count = 3 * static_cast<size_t>(n);  // coordinates
  const FrameEncoding encoding = frame.encoding;
  if (encoding != FrameEncoding::kRawFloat32 && encoding != FrameEncoding::kQuantized &&
      encoding != FrameEncoding::kQuantizedDelta && encoding != FrameEncoding::kQuantizedLinear) {
    return absl::InvalidArgumentError(
        absl::StrFormat("frame has unknown encoding %d", static_cast<int>(encoding)));
  }
  if (encoding == FrameEncoding::kQuantizedDelta) {
    if (previous_.empty()) {
      return absl::InvalidArgumentError(
          "delta frame without a previous quantised frame to apply it to (none decoded yet, or "
          "the decoder was Reset, or the last frame was raw)");
    }
    if (previous_.size() != count) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "delta frame has %d vertices but the previous frame had %d", n, previous_.size() / 3));
    }
  }
  if (encoding == FrameEncoding::kQuantizedLinear) {
    if (previous2_.empty()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "linear frame without two previous quantised frames to extrapolate (%s since the last "
          "key frame; none after Reset or a raw frame)",
          previous_.empty() ? "none decoded" : "only one decoded"));
    }
    if (previous_.size() != count || previous2_.size() != count) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "linear frame has %d vertices but the previous frames had %d", n, previous_.size() / 3));
    }
  }

  std::string_view payload = frame.bytes;
  if (frame.deflated) {
    RIGLESS_ASSIGN_OR_RETURN(const size_t size, Inflate(frame.bytes, kMaxBytesPerCoordinate * count,
                                                        inflated_, inflated_capacity_));
    payload = std::string_view(reinterpret_cast<const char*>(inflated_.get()), size);
  }

  Vertices out(n, 3);
  float* xyz = out.data();
  if (encoding == FrameEncoding::kRawFloat32) {
    if (payload.size() != 4 * count) {
      return absl::InvalidArgumentError(
          absl::StrFormat("raw float32 frame has %d bytes of data; %d vertices need exactly %d",
                          payload.size(), n, 4 * count));
    }
    if constexpr (std::endian::native == std::endian::little) {
      std::memcpy(xyz, payload.data(), payload.size());
    } else {
      for (size_t k = 0; k < count; ++k) {
        uint32_t bits = 0;
        for (int b = 0; b < 4; ++b) {
          bits |= static_cast<uint32_t>(static_cast<unsigned char>(payload[4 * k + b])) << (8 * b);
        }
        xyz[k] = std::bit_cast<float>(bits);
      }
    }
    // The encoder never sends non-finite values; a peer that does is broken,
    // and NaN positions would poison every consumer downstream.
    for (size_t k = 0; k < count; ++k) {
      if (!std::isfinite(xyz[k])) {
        return absl::InvalidArgumentError(
            absl::StrFormat("raw float32 frame: vertex %d has a non-finite %s coordinate (%g)",
                            k / 3, kAxisNames[k % 3], xyz[k]));
      }
    }
    previous_.clear();
    previous2_.clear();
    return out;
  }

  const bool delta = encoding == FrameEncoding::kQuantizedDelta;
  const bool linear = encoding == FrameEncoding::kQuantizedLinear;
  const char* const kind = linear ? "linear" : delta ? "delta" : "key";
  const AxisLevels levels = LevelsOf(box_, options_);
  const auto* const begin = reinterpret_cast<const uint8_t*>(payload.data());
  const auto* const end = begin + payload.size();
  const auto* p = begin;
  const auto truncated = [&](size_t k) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s frame data ends after %d of %d coordinates (%d bytes)", kind, k, count,
                        payload.size()));
  };
  current_.resize(count);
  for (size_t k = 0; k < count; ++k) {
    if (p == end) return truncated(k);
    const uint8_t* const start = p;
    uint32_t z = *p & 0x7F;
    if (*p++ & 0x80) {
      for (int shift = 7;; shift += 7) {
        if (p == end) return truncated(k);
        const uint8_t byte = *p++;
        // The fifth byte holds bits 28..31: anything above them, or a sixth
        // byte, does not fit 32 bits.
        if (shift == 28 && byte > 0x0F) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "varint of coordinate %d (vertex %d, axis %s) at byte %d is longer than 32 bits", k,
              k % n, kAxisNames[k / n], start - begin));
        }
        z |= static_cast<uint32_t>(byte & 0x7F) << shift;
        if (!(byte & 0x80)) break;
      }
    }
    const int32_t d = UnZigZag(z);
    const int64_t prediction = linear  ? 2 * int64_t{previous_[k]} - previous2_[k]
                               : delta ? int64_t{previous_[k]}
                                       : 0;
    const int64_t q = prediction + d;
    const int axis = static_cast<int>(k / n);
    if (q < 0 || q > levels.max[axis]) {
      if (linear) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "linear frame: vertex %d, axis %s: prediction %d (2 * %d - %d) + residual %d = %d is "
            "outside 0..%d %s",
            k % n, kAxisNames[axis], prediction, previous_[k], previous2_[k], d, q,
            levels.max[axis], LevelsWhy(options_)));
      }
      if (delta) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "delta frame: vertex %d, axis %s: previous value %d + difference %d = %d is outside "
            "0..%d %s",
            k % n, kAxisNames[axis], previous_[k], d, q, levels.max[axis], LevelsWhy(options_)));
      }
      return absl::InvalidArgumentError(
          absl::StrFormat("key frame: vertex %d, axis %s: value %d is outside 0..%d %s", k % n,
                          kAxisNames[axis], q, levels.max[axis], LevelsWhy(options_)));
    }
    current_[k] = static_cast<int32_t>(q);
  }
  if (p != end) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s frame data has %d bytes after the last of %d coordinates", kind, end - p, count));
  }

  for (int a = 0; a < 3; ++a) {
    const double lo = levels.lo[a], hi = levels.hi[a], step = levels.step[a];
    const int32_t* q = current_.data() + a * static_cast<size_t>(n);
    // The top level of a step-quantised axis may lie up to a step past max;
    // capping at max only moves the value closer to the input (which was <= max).
    for (int i = 0; i < n; ++i) xyz[3 * i + a] = static_cast<float>(std::min(lo + q[i] * step, hi));
  }
  if (encoding == FrameEncoding::kQuantized) {
    previous2_.clear();
  } else {
    previous2_.swap(previous_);
  }
  previous_.swap(current_);
  return out;
}

}  // namespace rigless
