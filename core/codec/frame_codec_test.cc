#include "core/codec/frame_codec.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <Eigen/Geometry>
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
    EXPECT_EQ(encoded->encoding,
              f > 0 && delta ? FrameEncoding::kQuantizedDelta : FrameEncoding::kQuantized)
        << where;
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
  const std::vector<EncodedFrame> frames = Encode({});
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

TEST(FrameCodecSizeTest, DeltaDeflateFramesOfSmoothMotionAreMuchSmallerThanKeyFrames) {
  const std::vector<Vertices> frames = WalkCycle(31);
  const int n = static_cast<int>(frames[0].rows());
  const QuantizationBox box = BoxAround(frames[0]);
  struct Variant {
    const char* name;
    FrameCodecOptions options;
    double bytes = 0;  // mean over frames 1..
  };
  std::vector<Variant> variants = {
      {"key", {.delta = false, .deflate = false}},
      {"key+deflate", {.delta = false, .deflate = true}},
      {"delta", {.delta = true, .deflate = false}},
      {"delta+deflate", {.delta = true, .deflate = true}},
  };
  for (Variant& variant : variants) {
    Codec codec = MakeCodec(box, variant.options);
    double encode_s = 0, decode_s = 0;
    for (size_t f = 0; f < frames.size(); ++f) {
      const auto t0 = std::chrono::steady_clock::now();
      absl::StatusOr<EncodedFrame> encoded = codec.encoder.Encode(frames[f]);
      const auto t1 = std::chrono::steady_clock::now();
      ASSERT_TRUE(encoded.ok()) << encoded.status();
      ASSERT_NE(encoded->encoding, FrameEncoding::kRawFloat32) << "frame " << f << " left the box";
      absl::StatusOr<Vertices> decoded = codec.decoder.Decode(*encoded);
      const auto t2 = std::chrono::steady_clock::now();
      ASSERT_TRUE(decoded.ok()) << decoded.status();
      ExpectWithinHalfStep(frames[f], *decoded, QuantizationStep(box, 16), variant.name);
      if (f == 0) continue;  // the first frame is a key frame in every variant
      variant.bytes += encoded->bytes.size();
      encode_s += std::chrono::duration<double>(t1 - t0).count();
      decode_s += std::chrono::duration<double>(t2 - t1).count();
    }
    const int coded = static_cast<int>(frames.size()) - 1;
    variant.bytes /= coded;
    std::printf(
        "16 bits, %-13s: %7.0f bytes/frame = %5.2f bytes/vertex (raw: 12); "
        "encode %.2f ms, decode %.2f ms per frame of %d vertices\n",
        variant.name, variant.bytes, variant.bytes / n, 1e3 * encode_s / coded,
        1e3 * decode_s / coded, n);
  }
  const double key = variants[1].bytes;  // deflated key frames: the fair comparison
  const double delta = variants[3].bytes;
  EXPECT_LT(delta, 0.6 * key) << "delta+deflate " << delta << " vs key+deflate " << key;
  EXPECT_LT(delta, 0.6 * variants[0].bytes);
  EXPECT_LT(variants[3].bytes, variants[2].bytes);  // deflate helps delta frames
}

}  // namespace
}  // namespace rigless
