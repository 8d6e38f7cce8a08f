#include "core/codec/frame_codec.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

using ::testing::HasSubstr;

// Zigzag LEB128, written independently of the codec to forge frames.
void AppendVarint(int64_t value, std::string& out) {
  uint64_t z = (static_cast<uint64_t>(value) << 1) ^ static_cast<uint64_t>(value >> 63);
  while (z >= 0x80) {
    out.push_back(static_cast<char>(z | 0x80));
    z >>= 7;
  }
  out.push_back(static_cast<char>(z));
}

std::string Deflate(const std::string& in) {
  uLongf size = compressBound(in.size());
  std::string out(size, '\0');
  EXPECT_EQ(compress(reinterpret_cast<Bytef*>(out.data()), &size,
                     reinterpret_cast<const Bytef*>(in.data()), in.size()),
            Z_OK);
  out.resize(size);
  return out;
}

// `n` random points in [-1, 1]^3.
Vertices RandomVertices(int n, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(-1, 1);
  Vertices v(n, 3);
  for (int i = 0; i < n; ++i) v.row(i) << u(rng), u(rng), u(rng);
  return v;
}

// `frames` poses of `rest`: a slow rotation about y and a drift, plus
// per-vertex noise, all small enough to stay in BoxAround(rest).
std::vector<Vertices> MovingSequence(const Vertices& rest, int frames, std::mt19937& rng) {
  std::normal_distribution<float> noise(0, 0.002f);
  std::vector<Vertices> out;
  for (int f = 0; f < frames; ++f) {
    const float angle = 0.03f * f;
    const Eigen::Matrix3f r = Eigen::AngleAxisf(angle, Eigen::Vector3f::UnitY()).toRotationMatrix();
    Vertices v = rest * r.transpose();
    v.col(0).array() += 0.01f * f;
    for (int i = 0; i < v.rows(); ++i)
      v.row(i) += Eigen::RowVector3f(noise(rng), noise(rng), noise(rng));
    out.push_back(std::move(v));
  }
  return out;
}

// The file comment's bound: half a step, plus the float32 rounding of the result.
void ExpectWithinHalfStep(const Vertices& in, const Vertices& out, double step,
                          const std::string& where) {
  ASSERT_EQ(out.rows(), in.rows()) << where;
  double worst = 0;
  for (int i = 0; i < in.rows(); ++i) {
    for (int a = 0; a < 3; ++a) {
      const float x = in(i, a);
      // Half an ulp of the decoded float: the rounding of its double value.
      const float y = std::abs(out(i, a));
      const double ulp = std::nextafter(y, std::numeric_limits<float>::infinity()) - y;
      const double err = std::abs(static_cast<double>(out(i, a)) - x);
      ASSERT_LE(err, step / 2 * (1 + 1e-9) + ulp / 2)
          << where << ": vertex " << i << " axis " << a << " in " << x << " out " << out(i, a);
      worst = std::max(worst, err);
    }
  }
  // The bound is not vacuous: with thousands of coordinates some come close.
  if (in.rows() >= 1000) {
    EXPECT_GT(worst, 0.4 * step) << where;
  }
}

struct Codec {
  FrameEncoder encoder;
  FrameDecoder decoder;
};

Codec MakeCodec(const QuantizationBox& box, const FrameCodecOptions& options) {
  absl::StatusOr<FrameEncoder> encoder = FrameEncoder::Create(box, options);
  absl::StatusOr<FrameDecoder> decoder = FrameDecoder::Create(box, options);
  EXPECT_TRUE(encoder.ok()) << encoder.status();
  EXPECT_TRUE(decoder.ok()) << decoder.status();
  return {*std::move(encoder), *std::move(decoder)};
}

QuantizationBox UnitBox() { return {Eigen::Vector3f::Constant(-1), Eigen::Vector3f::Constant(1)}; }

// ---------------------------------------------------------------------------
// Box, step, options

TEST(BoxAroundTest, GrowsEveryAxisByMarginTimesLargestExtent) {
  Vertices rest(3, 3);
  rest << 0, 0, 0,  //
      2, 1, 0.5f,   //
      1, -1, 0;
  const QuantizationBox box = BoxAround(rest, 0.5f);  // largest extent 2 (x) → grow 1
  EXPECT_TRUE(box.min.isApprox(Eigen::Vector3f(-1, -2, -1))) << box.min.transpose();
  EXPECT_TRUE(box.max.isApprox(Eigen::Vector3f(3, 2, 1.5f))) << box.max.transpose();
  const QuantizationBox tight = BoxAround(rest, 0);
  EXPECT_TRUE(tight.min.isApprox(Eigen::Vector3f(0, -1, 0)));
  EXPECT_TRUE(tight.max.isApprox(Eigen::Vector3f(2, 1, 0.5f)));
}

TEST(BoxAroundTest, DefaultMarginIsHalf) {
  const Vertices rest = testing::StickFigure(1).vertices;
  const QuantizationBox a = BoxAround(rest);
  const QuantizationBox b = BoxAround(rest, 0.5f);
  EXPECT_EQ(a.min, b.min);
  EXPECT_EQ(a.max, b.max);
}

TEST(BoxAroundTest, DegenerateInputGivesABoxCreateRejects) {
  Vertices point(2, 3);
  point << 1, 2, 3, 1, 2, 3;
  Vertices nan_rest = point;
  nan_rest(1, 1) = std::numeric_limits<float>::quiet_NaN();
  Vertices good(2, 3);
  good << 0, 0, 0, 1, 1, 1;
  const std::vector<std::pair<std::string, QuantizationBox>> cases = {
      {"empty", BoxAround(Vertices(0, 3))},
      {"single point", BoxAround(point)},
      {"NaN", BoxAround(nan_rest)},
      {"negative margin", BoxAround(good, -0.1f)},
      {"infinite margin", BoxAround(good, std::numeric_limits<float>::infinity())},
  };
  for (const auto& [name, box] : cases) {
    const absl::StatusOr<FrameEncoder> encoder = FrameEncoder::Create(box);
    EXPECT_EQ(encoder.status().code(), absl::StatusCode::kInvalidArgument) << name;
    EXPECT_THAT(encoder.status().ToString(), HasSubstr("QuantizationBox")) << name;
    EXPECT_FALSE(FrameDecoder::Create(box).ok()) << name;
  }
}

TEST(QuantizationStepTest, IsLargestAxisExtentOverLevels) {
  const QuantizationBox box{{0, 0, 0}, {1, 3, 2}};
  EXPECT_DOUBLE_EQ(QuantizationStep(box, 8), 3.0 / 255);
  EXPECT_DOUBLE_EQ(QuantizationStep(box, 16), 3.0 / 65535);
  EXPECT_DOUBLE_EQ(QuantizationStep(box, 24), 3.0 / 16777215);
}

TEST(FrameCodecOptionsTest, CreateNamesTheBadField) {
  const auto expect_rejected = [](const FrameCodecOptions& options, const std::string& field) {
    const absl::StatusOr<FrameEncoder> encoder = FrameEncoder::Create(UnitBox(), options);
    EXPECT_EQ(encoder.status().code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_THAT(encoder.status().ToString(), HasSubstr(field));
    const absl::StatusOr<FrameDecoder> decoder = FrameDecoder::Create(UnitBox(), options);
    EXPECT_EQ(decoder.status().code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_THAT(decoder.status().ToString(), HasSubstr(field));
  };
  expect_rejected({.bits = 7}, "FrameCodecOptions.bits is 7");
  expect_rejected({.bits = 25}, "FrameCodecOptions.bits is 25");
  expect_rejected({.max_vertices = 0}, "FrameCodecOptions.max_vertices");
  expect_rejected({.max_vertices = 200'000'000}, "FrameCodecOptions.max_vertices");
  const QuantizationBox flat{{0, 0, 0}, {1, 0, 1}};
  const absl::StatusOr<FrameEncoder> encoder = FrameEncoder::Create(flat);
  EXPECT_THAT(encoder.status().ToString(), HasSubstr("QuantizationBox.max.y"));
  EXPECT_TRUE(FrameEncoder::Create(UnitBox(), {.bits = 8}).ok());
  EXPECT_TRUE(FrameEncoder::Create(UnitBox(), {.bits = 24}).ok());
}

// ---------------------------------------------------------------------------
// Round trips

class RoundTripTest : public ::testing::TestWithParam<std::tuple<int, bool, bool>> {};

TEST_P(RoundTripTest, MovingRandomMeshWithinHalfStep) {
  const auto [bits, delta, deflate] = GetParam();
  std::mt19937 rng(bits * 4 + delta * 2 + deflate);
  const Vertices rest = RandomVertices(3000, rng);
  const QuantizationBox box = BoxAround(rest);
  const double step = QuantizationStep(box, bits);
  Codec codec = MakeCodec(box, {.bits = bits, .delta = delta, .deflate = deflate});
  const std::vector<Vertices> frames = MovingSequence(rest, 12, rng);
  for (size_t f = 0; f < frames.size(); ++f) {
    const std::string where = absl::StrCat("bits ", bits, " frame ", f);
    absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(frames[f]);
    ASSERT_TRUE(encoded.ok()) << where << ": " << encoded.status();
    EXPECT_EQ(encoded->vertex_count, 3000);
    if (f == 0 || !delta) {
      EXPECT_EQ(encoded->encoding, FrameEncoding::kQuantized) << where;
    } else if (f == 1) {
      EXPECT_EQ(encoded->encoding, FrameEncoding::kQuantizedDelta) << where;
    } else {
      EXPECT_THAT(encoded->encoding,
                  ::testing::AnyOf(FrameEncoding::kQuantizedDelta, FrameEncoding::kQuantizedLinear))
          << where;
    }
    if (!deflate) {
      EXPECT_FALSE(encoded->deflated);
    }
    absl::StatusOr<Vertices> decoded = codec.decoder.Decode(*encoded);
    ASSERT_TRUE(decoded.ok()) << where << ": " << decoded.status();
    ExpectWithinHalfStep(frames[f], *decoded, step, where);
  }
}

INSTANTIATE_TEST_SUITE_P(BitsDeltaDeflate, RoundTripTest,
                         ::testing::Combine(::testing::Values(8, 12, 16, 24), ::testing::Bool(),
                                            ::testing::Bool()),
                         [](const auto& info) {
                           return absl::StrCat("bits", std::get<0>(info.param),
                                               std::get<1>(info.param) ? "_delta" : "_key",
                                               std::get<2>(info.param) ? "_deflate" : "_plain");
                         });

TEST(FrameCodecTest, BoxCornersAndExtremesRoundTrip) {
  const QuantizationBox box{{-1, -2, 0}, {1, 2, 0.5f}};
  for (const int bits : {8, 16, 24}) {
    Codec codec = MakeCodec(box, {.bits = bits});
    Vertices v(3, 3);
    v << -1, -2, 0,  //
        1, 2, 0.5f,  //
        0, 0, 0.25f;
    absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(v);
    ASSERT_TRUE(encoded.ok()) << encoded.status();
    EXPECT_EQ(encoded->encoding, FrameEncoding::kQuantized);
    absl::StatusOr<Vertices> decoded = codec.decoder.Decode(*encoded);
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(decoded->row(0), v.row(0)) << bits;  // min and max are exact levels
    EXPECT_EQ(decoded->row(1), v.row(1)) << bits;
    ExpectWithinHalfStep(v, *decoded, QuantizationStep(box, bits), absl::StrCat(bits));
  }
}

// A vertex outside the box: sent raw, bit-exact; the chain restarts after it.
TEST(FrameCodecTest, RawFallbackWhenAVertexLeavesTheBoxThenChainRestarts) {
  std::mt19937 rng(7);
  const Vertices rest = RandomVertices(500, rng);
  const QuantizationBox box = BoxAround(rest);
  Codec codec = MakeCodec(box, {});
  std::vector<Vertices> frames = MovingSequence(rest, 6, rng);
  frames[2](123, 2) = box.max.z() + 0.5f;  // escapes in z
  frames[3](0, 0) = box.min.x() - 1e-3f;   // and again, on the next frame
  const std::vector<FrameEncoding> expected = {
      FrameEncoding::kQuantized,  FrameEncoding::kQuantizedDelta, FrameEncoding::kRawFloat32,
      FrameEncoding::kRawFloat32, FrameEncoding::kQuantized,      FrameEncoding::kQuantizedDelta};
  for (size_t f = 0; f < frames.size(); ++f) {
    absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(frames[f]);
    ASSERT_TRUE(encoded.ok()) << encoded.status();
    EXPECT_EQ(encoded->encoding, expected[f]) << "frame " << f;
    absl::StatusOr<Vertices> decoded = codec.decoder.Decode(*encoded);
    ASSERT_TRUE(decoded.ok()) << "frame " << f << ": " << decoded.status();
    if (expected[f] == FrameEncoding::kRawFloat32) {
      EXPECT_EQ(*decoded, frames[f]) << "frame " << f;  // nothing clamped or rounded
      if (!encoded->deflated) {
        EXPECT_EQ(encoded->bytes.size(), 12u * 500);
      }
    } else {
      ExpectWithinHalfStep(frames[f], *decoded, QuantizationStep(box, 16),
                           absl::StrCat("frame ", f));
    }
  }
}

TEST(FrameCodecTest, RawFrameIsLittleEndianInterleavedFloat32) {
  Codec codec = MakeCodec(UnitBox(), {.deflate = false});
  Vertices v(2, 3);
  v << 1.5f, -2, 3,  // out of the box
      0.25f, 0, -1;
  absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(v);
  ASSERT_TRUE(encoded.ok()) << encoded.status();
  ASSERT_EQ(encoded->encoding, FrameEncoding::kRawFloat32);
  EXPECT_FALSE(encoded->deflated);
  ASSERT_EQ(encoded->bytes.size(), 24u);
  // 1.5f = 0x3FC00000, little-endian.
  EXPECT_EQ(encoded->bytes.substr(0, 4), std::string("\x00\x00\xC0\x3F", 4));
  // -2.0f (the second float, vertex 0's y) = 0xC0000000.
  EXPECT_EQ(encoded->bytes.substr(4, 4), std::string("\x00\x00\x00\xC0", 4));
}

TEST(FrameCodecTest, KeyFrameLayoutIsPlanarZigzagVarints) {
  const QuantizationBox box{{0, 0, 0}, {255, 255, 255}};  // at 8 bits, q == x
  Codec codec = MakeCodec(box, {.bits = 8, .deflate = false});
  Vertices v(2, 3);
  v << 1, 2, 3,  //
      100, 200, 255;
  absl::StatusOr<EncodedFrame> key = codec.encoder.Encode(v);
  ASSERT_TRUE(key.ok()) << key.status();
  std::string expected;
  for (const int q : {1, 100, 2, 200, 3, 255}) AppendVarint(q, expected);
  EXPECT_EQ(key->bytes, expected);
  v << 0, 2, 4,  //
      100, 190, 255;
  absl::StatusOr<EncodedFrame> delta = codec.encoder.Encode(v);
  ASSERT_TRUE(delta.ok()) << delta.status();
  ASSERT_EQ(delta->encoding, FrameEncoding::kQuantizedDelta);
  expected.clear();
  for (const int d : {-1, 0, 0, -10, 1, 0}) AppendVarint(d, expected);
  EXPECT_EQ(delta->bytes, expected);
}

TEST(FrameCodecTest, ResetAndVertexCountChangeStartAKeyFrame) {
  std::mt19937 rng(3);
  const Vertices rest = RandomVertices(100, rng);
  Codec codec = MakeCodec(BoxAround(rest), {});
  ASSERT_EQ(codec.encoder.Encode(rest)->encoding, FrameEncoding::kQuantized);
  ASSERT_EQ(codec.encoder.Encode(rest)->encoding, FrameEncoding::kQuantizedDelta);
  codec.encoder.Reset();
  EXPECT_EQ(codec.encoder.Encode(rest)->encoding, FrameEncoding::kQuantized);
  EXPECT_EQ(codec.encoder.Encode(rest)->encoding, FrameEncoding::kQuantizedDelta);
  const Vertices fewer = rest.topRows(99);
  EXPECT_EQ(codec.encoder.Encode(fewer)->encoding, FrameEncoding::kQuantized);
  EXPECT_EQ(codec.encoder.Encode(fewer)->encoding, FrameEncoding::kQuantizedDelta);
}

// ---------------------------------------------------------------------------
// Encoder errors

TEST(FrameEncoderTest, RejectsNonFiniteNamingVertexAndAxisAndKeepsState) {
  std::mt19937 rng(5);
  const Vertices rest = RandomVertices(50, rng);
  Codec codec = MakeCodec(BoxAround(rest), {});
  ASSERT_TRUE(codec.encoder.Encode(rest).ok());
  Vertices bad = rest;
  bad(3, 0) = 100;  // out of the box first: NaN must still be found
  bad(17, 1) = std::numeric_limits<float>::quiet_NaN();
  absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(bad);
  EXPECT_EQ(encoded.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(encoded.status().ToString(), HasSubstr("vertex 17"));
  EXPECT_THAT(encoded.status().ToString(), HasSubstr("y coordinate"));
  bad(17, 1) = 0;
  bad(3, 0) = 0;
  bad(42, 2) = -std::numeric_limits<float>::infinity();
  encoded = codec.encoder.Encode(bad);
  EXPECT_THAT(encoded.status().ToString(), HasSubstr("vertex 42 has a non-finite z"));
  // The failed calls did not break the chain.
  EXPECT_EQ(codec.encoder.Encode(rest)->encoding, FrameEncoding::kQuantizedDelta);
}

TEST(FrameEncoderTest, RejectsEmptyAndTooManyVertices) {
  Codec codec = MakeCodec(UnitBox(), {.max_vertices = 10});
  absl::StatusOr<EncodedFrame> empty = codec.encoder.Encode(Vertices(0, 3));
  EXPECT_EQ(empty.status().code(), absl::StatusCode::kInvalidArgument);
  absl::StatusOr<EncodedFrame> big = codec.encoder.Encode(Vertices::Zero(11, 3));
  EXPECT_EQ(big.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(big.status().ToString(), HasSubstr("max_vertices"));
  EXPECT_TRUE(codec.encoder.Encode(Vertices::Zero(10, 3)).ok());
}

// ---------------------------------------------------------------------------
// Decoder errors

class FrameDecoderErrorTest : public ::testing::Test {
 protected:
  static constexpr int kN = 1024;

  void SetUp() override {
    std::mt19937 rng(11);
    rest_ = RandomVertices(kN, rng);
    box_ = BoxAround(rest_);
    frames_ = MovingSequence(rest_, 3, rng);
  }

  // Frames 0 (key) and 1 (delta) of a stream with `options`.
  std::vector<EncodedFrame> Encode(const FrameCodecOptions& options) {
    FrameEncoder encoder = *FrameEncoder::Create(box_, options);
    std::vector<EncodedFrame> out;
    for (const Vertices& v : frames_) out.push_back(*encoder.Encode(v));
    return out;
  }

  FrameDecoder Decoder(const FrameCodecOptions& options = {}) {
    return *FrameDecoder::Create(box_, options);
  }

  // Decoding fails with INVALID_ARGUMENT and a message containing `text`.
  static void ExpectError(FrameDecoder& decoder, const EncodedFrame& frame,
                          const std::string& text) {
    absl::StatusOr<Vertices> decoded = decoder.Decode(frame);
    EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument) << text;
    EXPECT_THAT(decoded.status().ToString(), HasSubstr(text));
  }

  Vertices rest_;
  QuantizationBox box_;
  std::vector<Vertices> frames_;
};

TEST_F(FrameDecoderErrorTest, Truncated) {
  const std::vector<EncodedFrame> frames = Encode({.deflate = false});
  FrameDecoder decoder = Decoder();
  EncodedFrame key = frames[0];
  key.bytes.resize(key.bytes.size() - 7);
  absl::StatusOr<Vertices> decoded = decoder.Decode(key);
  ASSERT_FALSE(decoded.ok());
  EXPECT_THAT(decoded.status().ToString(),
              ::testing::MatchesRegex(".*key frame data ends after [0-9]+ of 3072 coordinates.*"));
  key.bytes.clear();
  ExpectError(decoder, key, "ends after 0 of 3072 coordinates");
  // Cut inside a multi-byte varint.
  key = frames[0];
  ASSERT_TRUE(static_cast<unsigned char>(key.bytes[0]) & 0x80);
  key.bytes.resize(1);
  ExpectError(decoder, key, "ends after 0 of 3072 coordinates");
}

TEST_F(FrameDecoderErrorTest, ExtraBytes) {
  const std::vector<EncodedFrame> frames = Encode({.deflate = false});
  FrameDecoder decoder = Decoder();
  EncodedFrame key = frames[0];
  key.bytes += std::string(3, '\0');
  ExpectError(decoder, key, "3 bytes after the last of 3072 coordinates");
  // The same inside a deflated frame.
  key = frames[0];
  key.bytes = Deflate(key.bytes + "x");
  key.deflated = true;
  ExpectError(decoder, key, "1 bytes after the last of 3072 coordinates");
}

TEST_F(FrameDecoderErrorTest, CorruptAndTruncatedZlib) {
  const std::vector<EncodedFrame> frames = Encode({});
  ASSERT_TRUE(frames[0].deflated);
  FrameDecoder decoder = Decoder();
  EncodedFrame bad = frames[0];
  bad.bytes = "this is not zlib";
  ExpectError(decoder, bad, "not valid zlib data");
  bad = frames[0];
  bad.bytes[bad.bytes.size() / 2] ^= 0x55;  // damaged payload or checksum
  bad.bytes[bad.bytes.size() / 2 + 1] ^= 0x55;
  absl::StatusOr<Vertices> decoded = decoder.Decode(bad);
  EXPECT_EQ(decoded.status().code(), absl::StatusCode::kInvalidArgument);
  bad = frames[0];
  bad.bytes[bad.bytes.size() - 1] ^= 0x01;  // Adler-32 checksum
  ExpectError(decoder, bad, "not valid zlib data");
  bad = frames[0];
  bad.bytes.resize(bad.bytes.size() - 10);
  ExpectError(decoder, bad, "truncated");
  bad.bytes.clear();
  ExpectError(decoder, bad, "truncated");
  bad = frames[0];
  bad.bytes += "zz";
  ExpectError(decoder, bad, "2 bytes after the end of the zlib stream");
  // Not deflated, but marked so.
  bad = Encode({.deflate = false})[0];
  bad.deflated = true;
  ExpectError(decoder, bad, "not valid zlib data");
  // After all that, the decoder still works.
  EXPECT_TRUE(decoder.Decode(frames[0]).ok());
}

TEST_F(FrameDecoderErrorTest, DeltaWithoutPrevious) {
  const std::vector<EncodedFrame> frames = Encode({.linear = false});
  ASSERT_EQ(frames[2].encoding, FrameEncoding::kQuantizedDelta);
  ASSERT_EQ(frames[1].encoding, FrameEncoding::kQuantizedDelta);
  FrameDecoder decoder = Decoder();
  ExpectError(decoder, frames[1], "delta frame without a previous");
  ASSERT_TRUE(decoder.Decode(frames[0]).ok());
  ASSERT_TRUE(decoder.Decode(frames[1]).ok());
  decoder.Reset();
  ExpectError(decoder, frames[2], "delta frame without a previous");
  // A raw frame ends the chain too.
  Vertices escaped = rest_;
  escaped(0, 0) = 1e6f;
  FrameEncoder encoder = *FrameEncoder::Create(box_, {});
  ASSERT_TRUE(decoder.Decode(frames[0]).ok());
  const EncodedFrame raw = *encoder.Encode(escaped);
  ASSERT_EQ(raw.encoding, FrameEncoding::kRawFloat32);
  ASSERT_TRUE(decoder.Decode(raw).ok());
  ExpectError(decoder, frames[1], "delta frame without a previous");
}

TEST_F(FrameDecoderErrorTest, VertexCountMismatchAndLimits) {
  const std::vector<EncodedFrame> frames = Encode({});
  FrameDecoder decoder = Decoder({.max_vertices = kN});
  ASSERT_TRUE(decoder.Decode(frames[0]).ok());
  EncodedFrame delta = frames[1];
  delta.vertex_count = kN - 1;
  ExpectError(decoder, delta, "delta frame has 1023 vertices but the previous frame had 1024");
  EncodedFrame zero = frames[0];
  zero.vertex_count = 0;
  ExpectError(decoder, zero, "frame has 0 vertices");
  zero.vertex_count = -5;
  ExpectError(decoder, zero, "frame has -5 vertices");
  EncodedFrame over = frames[0];
  over.vertex_count = kN + 1;
  ExpectError(decoder, over, "max_vertices");
  // A key frame that claims another vertex count than its data has (not
  // deflated: deflated, it would already exceed the inflate limit).
  EncodedFrame key = Encode({.deflate = false})[0];
  key.vertex_count = kN / 2;
  ExpectError(decoder, key, "bytes after the last of 1536 coordinates");
  // None of these disturbed the chain.
  EXPECT_TRUE(decoder.Decode(frames[1]).ok());
}

TEST_F(FrameDecoderErrorTest, ZipBombOverInflateLimit) {
  FrameDecoder decoder = Decoder();
  EncodedFrame bomb;
  bomb.encoding = FrameEncoding::kQuantized;
  bomb.deflated = true;
  bomb.vertex_count = 10;
  bomb.bytes = Deflate(std::string(10 * 3 * 5 + 1, '\x01'));
  ExpectError(decoder, bomb, "beyond the limit of 150 bytes");
  bomb.bytes = Deflate(std::string(100'000'000, '\0'));  // ~100 KB compressed
  ExpectError(decoder, bomb, "beyond the limit of 150 bytes");
  // Exactly at the limit: inflates, then fails as too long a payload.
  bomb.bytes = Deflate(std::string(150, '\0'));
  ExpectError(decoder, bomb, "bytes after the last of 30 coordinates");
}

TEST_F(FrameDecoderErrorTest, VarintOverflowAndValuesOutOfRange) {
  FrameDecoder decoder = Decoder({.bits = 16});
  EncodedFrame key;
  key.encoding = FrameEncoding::kQuantized;
  key.vertex_count = 2;
  key.bytes = std::string("\x02") + std::string(4, '\xFF') + "\x10" + std::string(4, '\0');
  ExpectError(decoder, key, "varint of coordinate 1 (vertex 1, axis x) at byte 1 is longer");
  key.bytes = std::string("\x02") + std::string(5, '\xFF') + "\x01" + std::string(4, '\0');
  ExpectError(decoder, key, "longer than 32 bits");

  std::string bytes;
  for (const int64_t q : {0, 1, 2, 65536, 4, 5}) AppendVarint(q, bytes);
  key.bytes = bytes;
  ExpectError(decoder, key, "key frame: vertex 1, axis y: value 65536 is outside 0..65535");
  bytes.clear();
  for (const int64_t q : {0, 1, 2, 3, -1, 5}) AppendVarint(q, bytes);
  key.bytes = bytes;
  ExpectError(decoder, key, "vertex 0, axis z: value -1 is outside");

  bytes.clear();
  for (const int64_t q : {0, 1, 2, 3, 65535, 5}) AppendVarint(q, bytes);
  key.bytes = bytes;
  ASSERT_TRUE(decoder.Decode(key).ok());
  EncodedFrame delta = key;
  delta.encoding = FrameEncoding::kQuantizedDelta;
  bytes.clear();
  for (const int64_t d : {0, 0, 0, 0, 1, 0}) AppendVarint(d, bytes);
  delta.bytes = bytes;
  ExpectError(decoder, delta, "vertex 0, axis z: previous value 65535 + difference 1 = 65536");
  bytes.clear();
  for (const int64_t d : {-1, 0, 0, 0, 0, 0}) AppendVarint(d, bytes);
  delta.bytes = bytes;
  ExpectError(decoder, delta, "vertex 0, axis x: previous value 0 + difference -1 = -1");
}

TEST_F(FrameDecoderErrorTest, UnknownEncodingAndBadRawFrames) {
  FrameDecoder decoder = Decoder();
  EncodedFrame frame;
  frame.encoding = static_cast<FrameEncoding>(7);
  frame.vertex_count = 1;
  frame.bytes = std::string(12, '\0');
  ExpectError(decoder, frame, "unknown encoding 7");
  frame.encoding = FrameEncoding::kRawFloat32;
  frame.bytes = std::string(11, '\0');
  ExpectError(decoder, frame, "raw float32 frame has 11 bytes of data; 1 vertices need exactly 12");
  frame.bytes = std::string(13, '\0');
  ExpectError(decoder, frame, "has 13 bytes");
  frame.bytes = std::string(12, '\0');
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(frame.bytes.data() + 8, &nan, 4);
  ExpectError(decoder, frame, "vertex 0 has a non-finite z coordinate");
}

// ---------------------------------------------------------------------------
// Step quantisation and linear prediction

TEST(StepForMaxErrorTest, LargestFloatWhoseErrorWithRoundingIsWithinTheBound) {
  const QuantizationBox box{{-1.5f, -0.2f, -1}, {1, 3.5f, 1}};  // largest |coordinate| 3.5
  const double half_ulp = 0.5 * (std::nextafter(3.5f, 4.0f) - 3.5f);
  for (const double e : {1e-4, 1.8e-4, 3.3e-6, 0.05, 1.0 / 3}) {
    const float step = StepForMaxError(e, box);
    EXPECT_GT(step, 0) << e;
    EXPECT_LE(static_cast<double>(step) / 2 + half_ulp, e) << e;
    const float next = std::nextafter(step, std::numeric_limits<float>::infinity());
    EXPECT_GT(static_cast<double>(next) / 2 + half_ulp, e) << e;
  }
  EXPECT_EQ(StepForMaxError(half_ulp, box), 0);  // nothing left for quantisation
  EXPECT_EQ(StepForMaxError(0, box), 0);
  EXPECT_EQ(StepForMaxError(-1, box), 0);
  EXPECT_EQ(StepForMaxError(std::numeric_limits<double>::quiet_NaN(), box), 0);
  EXPECT_EQ(StepForMaxError(std::numeric_limits<double>::infinity(), box), 0);
  EXPECT_EQ(StepForMaxError(1e-4, BoxAround(Vertices(0, 3))), 0);
}

TEST(QuantizationStepTest, StepOverridesBits) {
  const QuantizationBox box{{0, 0, 0}, {1, 3, 2}};
  EXPECT_DOUBLE_EQ(QuantizationStep(box, FrameCodecOptions{.bits = 12}), 3.0 / 4095);
  EXPECT_DOUBLE_EQ(QuantizationStep(box, FrameCodecOptions{.bits = 12, .step = 0.01}), 0.01);
}

TEST(FrameCodecOptionsTest, CreateRejectsBadStepNamingTheFieldAndTheLimit) {
  const auto expect_rejected = [](double step, const std::string& text) {
    const FrameCodecOptions options{.step = step};
    const absl::StatusOr<FrameEncoder> encoder = FrameEncoder::Create(UnitBox(), options);
    EXPECT_EQ(encoder.status().code(), absl::StatusCode::kInvalidArgument) << step;
    EXPECT_THAT(encoder.status().ToString(), HasSubstr("FrameCodecOptions.step is")) << step;
    EXPECT_THAT(encoder.status().ToString(), HasSubstr(text)) << step;
    const absl::StatusOr<FrameDecoder> decoder = FrameDecoder::Create(UnitBox(), options);
    EXPECT_EQ(decoder.status().code(), absl::StatusCode::kInvalidArgument) << step;
    EXPECT_THAT(decoder.status().ToString(), HasSubstr(text)) << step;
  };
  expect_rejected(-0.01, "finite and >= 0");
  expect_rejected(std::numeric_limits<double>::quiet_NaN(), "finite and >= 0");
  expect_rejected(std::numeric_limits<double>::infinity(), "finite and >= 0");
  // The unit box spans 2 on every axis: at most 2^24-1 levels needs step >= 2 / (2^24-1).
  const double smallest = 2.0 / ((1 << 24) - 1);
  expect_rejected(smallest / 2, "must be at least 1.192092");
  expect_rejected(smallest / 2, "2^24-1 = 16777215 levels");
  expect_rejected(1e-300, "must be at least");
  EXPECT_TRUE(FrameEncoder::Create(UnitBox(), {.step = smallest * 1.000001}).ok());
  EXPECT_TRUE(FrameDecoder::Create(UnitBox(), {.step = smallest * 1.000001}).ok());
  EXPECT_TRUE(FrameEncoder::Create(UnitBox(), {.step = 100}).ok());  // one level per axis
  // bits is still checked, though step overrides it.
  EXPECT_FALSE(FrameEncoder::Create(UnitBox(), {.bits = 30, .step = 0.01}).ok());
}

class StepRoundTripTest : public ::testing::TestWithParam<std::tuple<double, bool, bool>> {};

TEST_P(StepRoundTripTest, MovingRandomMeshWithinHalfStepOnEveryAxis) {
  const auto [step, linear, deflate] = GetParam();
  std::mt19937 rng(static_cast<unsigned>(step * 1e6) + linear * 2 + deflate);
  const Vertices rest = RandomVertices(3000, rng);
  const QuantizationBox box = BoxAround(rest);
  Codec codec = MakeCodec(box, {.step = step, .linear = linear, .deflate = deflate});
  const std::vector<Vertices> frames = MovingSequence(rest, 12, rng);
  for (size_t f = 0; f < frames.size(); ++f) {
    const std::string where = absl::StrCat("step ", step, " frame ", f);
    absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(frames[f]);
    ASSERT_TRUE(encoded.ok()) << where << ": " << encoded.status();
    ASSERT_NE(encoded->encoding, FrameEncoding::kRawFloat32) << where;
    if (!linear) {
      EXPECT_NE(encoded->encoding, FrameEncoding::kQuantizedLinear) << where;
    }
    absl::StatusOr<Vertices> decoded = codec.decoder.Decode(*encoded);
    ASSERT_TRUE(decoded.ok()) << where << ": " << decoded.status();
    ExpectWithinHalfStep(frames[f], *decoded, step, where);
  }
}

INSTANTIATE_TEST_SUITE_P(StepLinearDeflate, StepRoundTripTest,
                         ::testing::Combine(::testing::Values(1e-2, 3.6e-4, 1e-5),
                                            ::testing::Bool(), ::testing::Bool()),
                         [](const auto& info) {
                           return absl::StrCat(
                               "step", static_cast<int>(std::get<0>(info.param) * 1e5), "e_5",
                               std::get<1>(info.param) ? "_linear" : "_deltaonly",
                               std::get<2>(info.param) ? "_deflate" : "_plain");
                         });

// The top level of a step-quantised axis lies past max when the step does not divide the
// extent; a coordinate at max decodes within half a step and inside the box.
TEST(FrameCodecTest, StepQuantisedBoxCornersStayInTheBox) {
  const QuantizationBox box{{-1, -2, 0}, {1, 2, 0.5f}};
  for (const double step : {0.3, 0.07, 1e-3, 1.0}) {
    Codec codec = MakeCodec(box, {.step = step});
    Vertices v(3, 3);
    v << -1, -2, 0,  //
        1, 2, 0.5f,  //
        0.123f, -0.456f, 0.25f;
    absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(v);
    ASSERT_TRUE(encoded.ok()) << encoded.status();
    ASSERT_EQ(encoded->encoding, FrameEncoding::kQuantized);
    absl::StatusOr<Vertices> decoded = codec.decoder.Decode(*encoded);
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(decoded->row(0), v.row(0)) << step;  // min is level 0
    ExpectWithinHalfStep(v, *decoded, step, absl::StrCat(step));
    for (int a = 0; a < 3; ++a) {
      EXPECT_LE(decoded->col(a).maxCoeff(), box.max[a]) << step;
      EXPECT_GE(decoded->col(a).minCoeff(), box.min[a]) << step;
    }
  }
}

// `rest` moved by a smooth motion (rotation at a constant rate plus a drift).
Vertices SmoothFrame(const Vertices& rest, int f) {
  const Eigen::Matrix3f r =
      Eigen::AngleAxisf(0.02f * f, Eigen::Vector3f::UnitY()).toRotationMatrix();
  Vertices v = rest * r.transpose();
  v.col(0).array() += 0.01f * f;
  v.col(1).array() += 0.002f * f * f * 0.1f;
  return v;
}

// `rest` shaken back and forth: a direction reversal every frame.
Vertices AlternatingFrame(const Vertices& rest, int f) {
  Vertices v = rest;
  v.col(0).array() += (f % 2 == 0 ? 0.02f : -0.02f);
  v.col(2).array() += (f % 2 == 0 ? -0.01f : 0.01f);
  return v;
}

TEST(FrameCodecLinearTest, SmoothMotionIsLinearAlternatingMotionIsDelta) {
  std::mt19937 rng(21);
  const Vertices rest = RandomVertices(2000, rng);
  const QuantizationBox box = BoxAround(rest);
  for (const FrameCodecOptions& options :
       {FrameCodecOptions{}, FrameCodecOptions{.step = 2e-4}, FrameCodecOptions{.bits = 12}}) {
    const std::string where = absl::StrCat("bits ", options.bits, " step ", options.step);
    Codec smooth = MakeCodec(box, options);
    Codec jerky = MakeCodec(box, options);
    FrameCodecOptions no_linear = options;
    no_linear.linear = false;
    Codec smooth_delta = MakeCodec(box, no_linear);
    size_t linear_bytes = 0, delta_bytes = 0;
    for (int f = 0; f < 8; ++f) {
      const Vertices s = SmoothFrame(rest, f);
      const Vertices j = AlternatingFrame(rest, f);
      const EncodedFrame es = *smooth.encoder.Encode(s);
      const EncodedFrame ej = *jerky.encoder.Encode(j);
      const EncodedFrame ed = *smooth_delta.encoder.Encode(s);
      const FrameEncoding expected_smooth = f == 0   ? FrameEncoding::kQuantized
                                            : f == 1 ? FrameEncoding::kQuantizedDelta
                                                     : FrameEncoding::kQuantizedLinear;
      EXPECT_EQ(es.encoding, expected_smooth) << where << " frame " << f;
      EXPECT_EQ(ej.encoding, f == 0 ? FrameEncoding::kQuantized : FrameEncoding::kQuantizedDelta)
          << where << " frame " << f;
      EXPECT_NE(ed.encoding, FrameEncoding::kQuantizedLinear);
      if (f >= 2) {
        linear_bytes += es.bytes.size();
        delta_bytes += ed.bytes.size();
      }
      const double step = QuantizationStep(box, options);
      ExpectWithinHalfStep(s, *smooth.decoder.Decode(es), step, where);
      ExpectWithinHalfStep(j, *jerky.decoder.Decode(ej), step, where);
    }
    EXPECT_LT(linear_bytes, delta_bytes) << where;
  }
}

// A chain that switches between linear and delta frames decodes to exactly the
// positions a key frame of the same input gives (same integers on both sides).
TEST(FrameCodecLinearTest, MixedChainsDecodeExactly) {
  std::mt19937 rng(22);
  const Vertices rest = RandomVertices(1500, rng);
  const QuantizationBox box = BoxAround(rest);
  for (const FrameCodecOptions& options :
       {FrameCodecOptions{.step = 3e-4}, FrameCodecOptions{.bits = 16},
        FrameCodecOptions{.step = 3e-4, .deflate = false}}) {
    Codec chain = MakeCodec(box, options);
    FrameCodecOptions key_options = options;
    key_options.delta = false;
    Codec keys = MakeCodec(box, key_options);
    std::vector<FrameEncoding> seen;
    for (int f = 0; f < 24; ++f) {
      // Smooth for a while, then shaking, then smooth again.
      const Vertices v = (f / 6) % 2 == 0 ? SmoothFrame(rest, f) : AlternatingFrame(rest, f);
      const EncodedFrame encoded = *chain.encoder.Encode(v);
      seen.push_back(encoded.encoding);
      absl::StatusOr<Vertices> decoded = chain.decoder.Decode(encoded);
      ASSERT_TRUE(decoded.ok()) << "frame " << f << ": " << decoded.status();
      const Vertices reference = *keys.decoder.Decode(*keys.encoder.Encode(v));
      ASSERT_EQ(*decoded, reference) << "frame " << f;
    }
    EXPECT_NE(std::count(seen.begin(), seen.end(), FrameEncoding::kQuantizedLinear), 0);
    EXPECT_GT(std::count(seen.begin() + 2, seen.end(), FrameEncoding::kQuantizedDelta), 0);
  }
}

TEST(FrameCodecLinearTest, LinearFrameLayoutIsResidualToTheExtrapolation) {
  const QuantizationBox box{{0, 0, 0}, {255, 255, 255}};  // at 8 bits, q == x
  Codec codec = MakeCodec(box, {.bits = 8, .deflate = false});
  const std::vector<std::vector<float>> q = {
      {10, 100, 50, 20, 30, 200}, {12, 104, 50, 21, 33, 190}, {14, 109, 51, 22, 36, 180}};
  std::vector<EncodedFrame> frames;
  for (const std::vector<float>& values : q) {
    Vertices v(2, 3);
    v << values[0], values[2], values[4],  //
        values[1], values[3], values[5];
    frames.push_back(*codec.encoder.Encode(v));
    absl::StatusOr<Vertices> decoded = codec.decoder.Decode(frames.back());
    ASSERT_TRUE(decoded.ok()) << decoded.status();
    EXPECT_EQ(*decoded, v);
  }
  ASSERT_EQ(frames[2].encoding, FrameEncoding::kQuantizedLinear);
  std::string expected;
  for (size_t k = 0; k < 6; ++k) AppendVarint(q[2][k] - 2 * q[1][k] + q[0][k], expected);
  EXPECT_EQ(frames[2].bytes, expected);  // 0, 1, 1, 0, 0, 0
}

// Reset, raw frames and a change of vertex count all restart the chain; linear
// frames come back two frames after the key frame.
TEST(FrameCodecLinearTest, ResetRawFallbackAndVertexCountRestartTheChain) {
  std::mt19937 rng(23);
  const Vertices rest = RandomVertices(400, rng);
  const QuantizationBox box = BoxAround(rest);
  Codec codec = MakeCodec(box, {.step = 1e-3});
  using E = FrameEncoding;
  struct Step {
    Vertices v;
    E expected;
    bool reset = false;
  };
  Vertices escaped = SmoothFrame(rest, 3);
  escaped(7, 1) = box.max.y() + 0.1f;
  const Vertices fewer = rest.topRows(399);
  std::vector<Step> steps = {
      {SmoothFrame(rest, 0), E::kQuantized},
      {SmoothFrame(rest, 1), E::kQuantizedDelta},
      {SmoothFrame(rest, 2), E::kQuantizedLinear},
      {escaped, E::kRawFloat32},
      {SmoothFrame(rest, 4), E::kQuantized},
      {SmoothFrame(rest, 5), E::kQuantizedDelta},
      {SmoothFrame(rest, 6), E::kQuantizedLinear},
      {SmoothFrame(rest, 7), E::kQuantized, /*reset=*/true},
      {SmoothFrame(rest, 8), E::kQuantizedDelta},
      {SmoothFrame(rest, 9), E::kQuantizedLinear},
      {SmoothFrame(fewer, 10), E::kQuantized},
      {SmoothFrame(fewer, 11), E::kQuantizedDelta},
      {SmoothFrame(fewer, 12), E::kQuantizedLinear},
  };
  for (size_t f = 0; f < steps.size(); ++f) {
    if (steps[f].reset) {
      codec.encoder.Reset();
      codec.decoder.Reset();
    }
    absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(steps[f].v);
    ASSERT_TRUE(encoded.ok()) << encoded.status();
    EXPECT_EQ(encoded->encoding, steps[f].expected) << "frame " << f;
    absl::StatusOr<Vertices> decoded = codec.decoder.Decode(*encoded);
    ASSERT_TRUE(decoded.ok()) << "frame " << f << ": " << decoded.status();
    if (encoded->encoding == E::kRawFloat32) {
      EXPECT_EQ(*decoded, steps[f].v);
    } else {
      ExpectWithinHalfStep(steps[f].v, *decoded, 1e-3, absl::StrCat("frame ", f));
    }
  }
}

TEST_F(FrameDecoderErrorTest, LinearWithoutTwoPreviousOrMismatchedOrOutOfRange) {
  // Frames 0..3 of a smooth motion: key, delta, linear, linear.
  std::vector<Vertices> smooth;
  for (int f = 0; f < 4; ++f) smooth.push_back(SmoothFrame(rest_, f));
  FrameEncoder encoder = *FrameEncoder::Create(box_, {.step = 1e-3});
  std::vector<EncodedFrame> frames;
  for (const Vertices& v : smooth) frames.push_back(*encoder.Encode(v));
  ASSERT_EQ(frames[2].encoding, FrameEncoding::kQuantizedLinear);
  ASSERT_EQ(frames[3].encoding, FrameEncoding::kQuantizedLinear);
  FrameDecoder decoder = Decoder({.step = 1e-3, .max_vertices = kN});
  ExpectError(decoder, frames[2], "linear frame without two previous quantised frames");
  ASSERT_TRUE(decoder.Decode(frames[0]).ok());
  ExpectError(decoder, frames[2], "(only one decoded since the last key frame");
  ASSERT_TRUE(decoder.Decode(frames[1]).ok());
  EncodedFrame fewer = frames[2];
  fewer.vertex_count = kN - 1;
  ExpectError(decoder, fewer, "linear frame has 1023 vertices but the previous frames had 1024");
  EncodedFrame truncated = frames[2];
  truncated.deflated = false;
  truncated.bytes = "\x02";
  ExpectError(decoder, truncated, "linear frame data ends after 1 of 3072 coordinates");
  // None of that disturbed the chain.
  ASSERT_TRUE(decoder.Decode(frames[2]).ok());
  ASSERT_TRUE(decoder.Decode(frames[3]).ok());
  decoder.Reset();
  ExpectError(decoder, frames[3], "linear frame without two previous");
  // A raw frame ends the chain.
  ASSERT_TRUE(decoder.Decode(frames[0]).ok());
  ASSERT_TRUE(decoder.Decode(frames[1]).ok());
  Vertices escaped = rest_;
  escaped(0, 0) = 1e6f;
  const EncodedFrame raw = *FrameEncoder::Create(box_, {.step = 1e-3})->Encode(escaped);
  ASSERT_TRUE(decoder.Decode(raw).ok());
  ExpectError(decoder, frames[2], "linear frame without two previous");

  // Reconstructed values outside the axis' levels, forged on a box of 0..10 with step 1
  // (levels 0..10).
  const QuantizationBox ten{{0, 0, 0}, {10, 10, 10}};
  FrameDecoder small = *FrameDecoder::Create(ten, {.step = 1});
  EncodedFrame key{FrameEncoding::kQuantized, false, 1, {}};
  for (const int64_t q : {11, 0, 0}) AppendVarint(q, key.bytes);
  ExpectError(small, key,
              "key frame: vertex 0, axis x: value 11 is outside 0..10 (the levels of step 1");
  key.bytes.clear();
  for (const int64_t q : {2, 5, 9}) AppendVarint(q, key.bytes);
  ASSERT_TRUE(small.Decode(key).ok());
  EncodedFrame delta{FrameEncoding::kQuantizedDelta, false, 1, {}};
  for (const int64_t d : {4, 0, 0}) AppendVarint(d, delta.bytes);  // x: 2 → 6
  ASSERT_TRUE(small.Decode(delta).ok());
  EncodedFrame linear{FrameEncoding::kQuantizedLinear, false, 1, {}};
  for (const int64_t r : {0, 0, 0}) AppendVarint(r, linear.bytes);  // x: 2·6 − 2 = 10
  absl::StatusOr<Vertices> at_top = small.Decode(linear);
  ASSERT_TRUE(at_top.ok()) << at_top.status();
  EXPECT_EQ((*at_top)(0, 0), 10);
  linear.bytes.clear();
  for (const int64_t r : {1, 0, 0}) AppendVarint(r, linear.bytes);  // x: 2·10 − 6 + 1 = 15
  ExpectError(small, linear,
              "linear frame: vertex 0, axis x: prediction 14 (2 * 10 - 6) + residual 1 = 15 is "
              "outside 0..10");
  linear.bytes.clear();
  for (const int64_t r : {-4, 0, -14}) AppendVarint(r, linear.bytes);  // z: 2·9 − 9 − 14 = −5
  ExpectError(small, linear, "axis z: prediction 9 (2 * 9 - 9) + residual -14 = -5");
}

// ---------------------------------------------------------------------------
// Size

// Stick figure at 30 fps swinging its arms and legs, bobbing and turning.
std::vector<Vertices> WalkCycle(int frames) {
  const Mesh figure = testing::StickFigure(3);
  const int per_part = figure.num_vertices() / 7;  // Concat of 7 equal icospheres
  // Part index → pivot (shoulder/hip) and swing phase; others move rigidly.
  const std::vector<std::pair<Eigen::Vector3f, float>> limbs = {{{0.16f, 1.3f, 0}, 0},
                                                                {{-0.16f, 1.3f, 0}, 3.14159f},
                                                                {{0.1f, 0.87f, 0}, 3.14159f},
                                                                {{-0.1f, 0.87f, 0}, 0}};
  std::vector<Vertices> out;
  for (int f = 0; f < frames; ++f) {
    const float t = f / 30.0f;
    Vertices v = figure.vertices;
    for (int l = 0; l < 4; ++l) {
      const float angle = 0.6f * std::sin(2 * 3.14159f * t + limbs[l].second);
      const Eigen::Matrix3f r =
          Eigen::AngleAxisf(angle, Eigen::Vector3f::UnitX()).toRotationMatrix();
      const Eigen::RowVector3f pivot = limbs[l].first.transpose();
      for (int i = (l + 2) * per_part; i < (l + 3) * per_part; ++i) {
        v.row(i) = (v.row(i) - pivot) * r.transpose() + pivot;
      }
    }
    const Eigen::Matrix3f turn =
        Eigen::AngleAxisf(0.2f * t, Eigen::Vector3f::UnitY()).toRotationMatrix();
    v = v * turn.transpose();
    v.col(1).array() += 0.02f * std::sin(4 * 3.14159f * t);
    v.col(2).array() += 0.5f * t;
    out.push_back(std::move(v));
  }
  return out;
}

// One stream of `frames` through an encoder and a decoder made with `options`: every frame
// stays in the box and decodes within half a step. Sizes, errors and times are of the frames
// after the first (a key frame in every coding).
struct StreamSizes {
  double bytes = 0;      // mean per frame
  double max_error = 0;  // over every frame, first included
  int linear_frames = 0;
  double encode_ms = 0, decode_ms = 0;  // mean per frame
};

StreamSizes CodeStream(const std::vector<Vertices>& frames, const QuantizationBox& box,
                       const FrameCodecOptions& options, const std::string& name) {
  Codec codec = MakeCodec(box, options);
  StreamSizes sizes;
  for (size_t f = 0; f < frames.size(); ++f) {
    const auto t0 = std::chrono::steady_clock::now();
    absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(frames[f]);
    const auto t1 = std::chrono::steady_clock::now();
    EXPECT_TRUE(encoded.ok()) << encoded.status();
    if (!encoded.ok()) return sizes;
    EXPECT_NE(encoded->encoding, FrameEncoding::kRawFloat32) << "frame " << f << " left the box";
    absl::StatusOr<Vertices> decoded = codec.decoder.Decode(*encoded);
    const auto t2 = std::chrono::steady_clock::now();
    EXPECT_TRUE(decoded.ok()) << decoded.status();
    if (!decoded.ok()) return sizes;
    ExpectWithinHalfStep(frames[f], *decoded, QuantizationStep(box, options), name);
    sizes.max_error = std::max(sizes.max_error,
                               static_cast<double>((*decoded - frames[f]).cwiseAbs().maxCoeff()));
    sizes.linear_frames += encoded->encoding == FrameEncoding::kQuantizedLinear;
    if (f == 0) continue;
    sizes.bytes += encoded->bytes.size();
    sizes.encode_ms += 1e3 * std::chrono::duration<double>(t1 - t0).count();
    sizes.decode_ms += 1e3 * std::chrono::duration<double>(t2 - t1).count();
  }
  const int coded = static_cast<int>(frames.size()) - 1;
  sizes.bytes /= coded;
  sizes.encode_ms /= coded;
  sizes.decode_ms /= coded;
  return sizes;
}

TEST(FrameCodecSizeTest, DeltaDeflateFramesOfSmoothMotionAreMuchSmallerThanKeyFrames) {
  const std::vector<Vertices> frames = WalkCycle(31);
  const int n = static_cast<int>(frames[0].rows());
  const QuantizationBox box = BoxAround(frames[0]);
  struct Variant {
    const char* name;
    FrameCodecOptions options;
    StreamSizes sizes = {};
  };
  std::vector<Variant> variants = {
      {"key", {.delta = false, .deflate = false}},
      {"key+deflate", {.delta = false, .deflate = true}},
      {"delta", {.delta = true, .deflate = false}},
      {"delta+deflate", {.delta = true, .deflate = true}},
  };
  for (Variant& variant : variants) {
    variant.sizes = CodeStream(frames, box, variant.options, variant.name);
    std::printf(
        "16 bits, %-13s: %7.0f bytes/frame = %5.2f bytes/vertex (raw: 12); "
        "encode %.2f ms, decode %.2f ms per frame of %d vertices\n",
        variant.name, variant.sizes.bytes, variant.sizes.bytes / n, variant.sizes.encode_ms,
        variant.sizes.decode_ms, n);
  }
  const double key = variants[1].sizes.bytes;  // deflated key frames: the fair comparison
  const double delta = variants[3].sizes.bytes;
  EXPECT_LT(delta, 0.6 * key) << "delta+deflate " << delta << " vs key+deflate " << key;
  EXPECT_LT(delta, 0.6 * variants[0].sizes.bytes);
  EXPECT_LT(variants[3].sizes.bytes, variants[2].sizes.bytes);  // deflate helps delta frames
}

// The issue-6 target: ≤ 2 bytes/vertex/frame at an error ≤ 1e-4 of the height. Step from
// the error bound vs 16 bits, each with and without linear prediction.
TEST(FrameCodecSizeTest, StepFromTheErrorBoundWithLinearPredictionIsSmallest) {
  const std::vector<Vertices> frames = WalkCycle(31);
  const int n = static_cast<int>(frames[0].rows());
  const QuantizationBox box = BoxAround(frames[0]);
  const double height = frames[0].col(1).maxCoeff() - frames[0].col(1).minCoeff();
  const double step = StepForMaxError(1e-4 * height, box);
  struct Variant {
    std::string name;
    FrameCodecOptions options;
    StreamSizes sizes = {};
  };
  std::vector<Variant> variants = {
      {"16 bits, delta", {.bits = 16, .linear = false}},
      {"16 bits, delta/linear", {.bits = 16}},
      {"step 2e-4 h, delta", {.step = step, .linear = false}},
      {"step 2e-4 h, delta/linear", {.step = step}},
  };
  const int coded = static_cast<int>(frames.size()) - 1;
  for (Variant& variant : variants) {
    variant.sizes = CodeStream(frames, box, variant.options, variant.name);
    std::printf(
        "%-26s: %5.2f bytes/vertex/frame, max error %.2e of the height, %2d/%d linear frames; "
        "encode %.2f ms, decode %.2f ms per frame of %d vertices\n",
        variant.name.c_str(), variant.sizes.bytes / n, variant.sizes.max_error / height,
        variant.sizes.linear_frames, coded, variant.sizes.encode_ms, variant.sizes.decode_ms, n);
  }
  EXPECT_LE(variants[2].sizes.max_error, 1e-4 * height);  // rounding to float32 included
  EXPECT_LE(variants[3].sizes.max_error, 1e-4 * height);
  EXPECT_LT(variants[1].sizes.bytes, variants[0].sizes.bytes);  // linear helps smooth motion
  EXPECT_LT(variants[3].sizes.bytes, variants[2].sizes.bytes);
  EXPECT_LT(variants[3].sizes.bytes, 0.7 * variants[0].sizes.bytes);
  EXPECT_LE(variants[3].sizes.bytes / n, 2.0);
}

}  // namespace
}  // namespace rigless
