#include "wire/wire.h"

#include <gtest/gtest.h>

#include <limits>
#include <random>

#include "core/skinning/rotation.h"
#include "google/rpc/status.pb.h"
#include "tests/testing/test_meshes.h"

namespace rigless::wire {
namespace {

TEST(WireTest, BoxRoundTripsAndRejectsBadRanges) {
  QuantizationBox box{Eigen::Vector3f(-1, 0, -2), Eigen::Vector3f(1, 2, 2)};
  v1::QuantizationBox proto;
  BoxToProto(box, &proto);
  absl::StatusOr<QuantizationBox> back = BoxFromProto(proto, "source_box");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->min, box.min);
  EXPECT_EQ(back->max, box.max);

  proto.set_max(1, -5);
  absl::StatusOr<QuantizationBox> bad = BoxFromProto(proto, "source_box");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("source_box axis y"), std::string::npos) << bad.status();
  proto.set_max(1, std::numeric_limits<float>::quiet_NaN());
  EXPECT_FALSE(BoxFromProto(proto, "source_box").ok());
  EXPECT_FALSE(BoxFromProto(v1::QuantizationBox(), "source_box").ok());
}

TEST(WireTest, CodingDefaultsAndLimits) {
  v1::FrameCoding coding;
  absl::StatusOr<FrameCodecOptions> options = CodingFromProto(coding, "options.output_coding");
  ASSERT_TRUE(options.ok());
  EXPECT_EQ(options->bits, 16);
  coding.set_bits(30);
  absl::StatusOr<FrameCodecOptions> bad = CodingFromProto(coding, "options.output_coding");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("options.output_coding.bits is 30"), std::string::npos);
  EXPECT_EQ(DefaultCoding().bits(), 16u);
  EXPECT_TRUE(DefaultCoding().delta());
}

TEST(WireTest, StepRoundTripsAndIsValidated) {
  v1::FrameCoding coding;
  CodingToProto(FrameCodecOptions{.bits = 12, .step = 0.25, .delta = true, .deflate = false},
                &coding);
  EXPECT_EQ(coding.bits(), 12u);
  EXPECT_EQ(coding.step(), 0.25f);
  absl::StatusOr<FrameCodecOptions> options = CodingFromProto(coding, "source_coding");
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->step, 0.25);
  EXPECT_EQ(options->bits, 12);
  EXPECT_TRUE(options->delta);
  EXPECT_FALSE(options->deflate);
  // With a step, max_error_of_height is informational (a resolved coding echoed back).
  coding.set_max_error_of_height(1e-4f);
  options = CodingFromProto(coding, "started.target_coding");
  ASSERT_TRUE(options.ok()) << options.status();
  EXPECT_EQ(options->step, 0.25);

  const auto expect_error = [](const v1::FrameCoding& c, const std::string& text) {
    absl::StatusOr<FrameCodecOptions> bad = CodingFromProto(c, "source_coding");
    ASSERT_FALSE(bad.ok()) << text;
    EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(bad.status().message().find(text), std::string::npos) << bad.status();
  };
  v1::FrameCoding bad;
  bad.set_step(-1);
  expect_error(bad, "source_coding.step is -1");
  bad.set_step(std::numeric_limits<float>::quiet_NaN());
  expect_error(bad, "source_coding.step is nan");
  bad.set_step(std::numeric_limits<float>::infinity());
  expect_error(bad, "must be finite");
  bad.set_step(0);
  bad.set_max_error_of_height(-1e-4f);
  expect_error(bad, "source_coding.max_error_of_height is -0.0001");
  // A source coding must carry its step: an error bound is only resolved for output.
  bad.set_max_error_of_height(1e-4f);
  expect_error(bad, "a coding as given must carry the step");
}

TEST(WireTest, ResolveCodingTurnsTheErrorBoundIntoAStep) {
  v1::FrameCoding coding = DefaultOutputCoding();
  EXPECT_FLOAT_EQ(coding.max_error_of_height(), 1e-4f);
  EXPECT_TRUE(coding.delta());
  EXPECT_TRUE(coding.deflate());
  const double height = 1.8;
  const QuantizationBox box{Eigen::Vector3f(-1, -1, -1), Eigen::Vector3f(1, 2, 1)};
  absl::StatusOr<FrameCodecOptions> options =
      ResolveCoding(coding, "options.output_coding", height, box);
  ASSERT_TRUE(options.ok()) << options.status();
  const double bound = static_cast<double>(1e-4f) * height;
  EXPECT_GT(options->step, 0.999 * 2 * bound);
  EXPECT_LE(options->step / 2, bound);                          // the error bound holds exactly
  EXPECT_EQ(options->step, static_cast<float>(options->step));  // travels as float exactly
  EXPECT_TRUE(options->delta);
  EXPECT_TRUE(options->deflate);
  // It reaches the client as the step, which then decodes as given.
  v1::FrameCoding resolved;
  CodingToProto(*options, &resolved);
  absl::StatusOr<FrameCodecOptions> client = CodingFromProto(resolved, "started.target_coding");
  ASSERT_TRUE(client.ok()) << client.status();
  EXPECT_EQ(client->step, options->step);
  // Without an error bound ResolveCoding is CodingFromProto.
  v1::FrameCoding bits;
  bits.set_bits(14);
  options = ResolveCoding(bits, "options.output_coding", height, box);
  ASSERT_TRUE(options.ok());
  EXPECT_EQ(options->bits, 14);
  EXPECT_EQ(options->step, 0);
  // An explicit step wins over the bound.
  coding.set_step(0.5f);
  EXPECT_EQ(ResolveCoding(coding, "options.output_coding", height, box)->step, 0.5);

  coding.set_step(0);
  coding.set_max_error_of_height(0.2f);
  absl::StatusOr<FrameCodecOptions> bad =
      ResolveCoding(coding, "options.output_coding", height, box);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("options.output_coding.max_error_of_height is 0.2"),
            std::string::npos)
      << bad.status();
  coding.set_max_error_of_height(1e-4f);
  bad = ResolveCoding(coding, "options.output_coding", 0, box);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("no extent in Y"), std::string::npos) << bad.status();
}

TEST(WireTest, MeshHeightIsTheYExtent) {
  Vertices v(3, 3);
  v << 0, -1, 5,  //
      9, 0.5f, -5, 1, 2, 0;
  EXPECT_DOUBLE_EQ(MeshHeight(v), 3);
  EXPECT_EQ(MeshHeight(Vertices(0, 3)), 0);
}

TEST(WireTest, LinearFramesRoundTripThroughTheMessage) {
  EncodedFrame frame{FrameEncoding::kQuantizedLinear, false, 1, std::string("\x01\x02\x00", 3)};
  v1::EncodedPositions proto;
  FrameToProto(frame, &proto);
  EXPECT_EQ(proto.encoding(), v1::POSITION_ENCODING_QUANTIZED_LINEAR);
  absl::StatusOr<EncodedFrame> back = FrameFromProto(proto);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->encoding, FrameEncoding::kQuantizedLinear);
  EXPECT_EQ(back->bytes, frame.bytes);
}

TEST(WireTest, FramesRoundTripThroughTheMessage) {
  EncodedFrame frame{FrameEncoding::kQuantizedDelta, true, 12, std::string("\x01\x02\x00", 3)};
  v1::EncodedPositions proto;
  FrameToProto(frame, &proto);
  absl::StatusOr<EncodedFrame> back = FrameFromProto(proto);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->encoding, frame.encoding);
  EXPECT_EQ(back->deflated, frame.deflated);
  EXPECT_EQ(back->vertex_count, 12);
  EXPECT_EQ(back->bytes, frame.bytes);
  proto.set_encoding(static_cast<v1::PositionEncoding>(9));
  EXPECT_FALSE(FrameFromProto(proto).ok());
}

TEST(WireTest, ErrorDetailIsReadFromTheStatusTrailer) {
  v1::ErrorDetail detail;
  detail.set_reason("MESH_NOT_FOUND");
  detail.add_missing_mesh_ids("ab");
  google::rpc::Status rich;
  rich.set_code(5);
  rich.add_details()->PackFrom(detail);
  const grpc::Status status(grpc::StatusCode::NOT_FOUND, "missing", rich.SerializeAsString());
  v1::ErrorDetail read;
  ASSERT_TRUE(ErrorDetailOf(status, &read));
  EXPECT_EQ(read.reason(), "MESH_NOT_FOUND");
  EXPECT_EQ(read.missing_mesh_ids(0), "ab");
  EXPECT_FALSE(ErrorDetailOf(grpc::Status(grpc::StatusCode::INTERNAL, "x"), &read));
}

// A target skin as the server would send it: a torus in a normalised frame (height 1 about
// the origin) with random top-4 weights over K parts, asset units 2.5× larger and shifted.
TargetSkin RandomSkin(int parts, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> unit(0, 1);
  TargetSkin skin;
  skin.rest = testing::Torus(40, 20, 0.4f, 0.1f, Eigen::Vector3f::Zero()).vertices;
  const int n = static_cast<int>(skin.rest.rows()), k = 4;
  skin.weights.num_parts = parts;
  skin.weights.parts.resize(n, k);
  skin.weights.weights.resize(n, k);
  for (int i = 0; i < n; ++i) {
    float sum = 0;
    for (int j = 0; j < k; ++j) {
      skin.weights.parts(i, j) = (i / 7 + j * 3) % parts;
      skin.weights.weights(i, j) = unit(rng) + 0.01f;
      sum += skin.weights.weights(i, j);
    }
    skin.weights.weights.row(i) /= sum;
  }
  skin.centres.resize(parts, 3);
  for (int p = 0; p < parts; ++p) {
    skin.centres.row(p) = Eigen::Vector3f(unit(rng) - 0.5f, unit(rng) - 0.5f, unit(rng) - 0.5f);
  }
  skin.centre = Eigen::Vector3f(0.3f, 1.1f, -0.2f);
  skin.scale = 2.5f;
  return skin;
}

PartTransforms RandomTransforms(int parts, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal(0, 1);
  PartTransforms t = PartTransforms::Identity(parts);
  for (int p = 0; p < parts; ++p) {
    t.rotations[p] =
        RotationVectorToMatrix(Eigen::Vector3f(normal(rng), normal(rng), normal(rng)) * 0.8f);
    t.translations[p] = Eigen::Vector3f(normal(rng), normal(rng), normal(rng)) * 0.3f;
  }
  return t;
}

TEST(WireTest, SkinRoundTripsExactly) {
  const TargetSkin skin = RandomSkin(12, 1);
  v1::PartSkin proto;
  ASSERT_TRUE(SkinToProto(skin, &proto).ok());
  std::string bytes;
  ASSERT_TRUE(proto.SerializeToString(&bytes));
  v1::PartSkin parsed;
  ASSERT_TRUE(parsed.ParseFromString(bytes));
  absl::StatusOr<TargetSkin> back = SkinFromProto(parsed, static_cast<int>(skin.rest.rows()));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->rest, skin.rest);
  EXPECT_EQ(back->weights.parts, skin.weights.parts);
  EXPECT_EQ(back->weights.weights, skin.weights.weights);
  EXPECT_EQ(back->centres, skin.centres);
  EXPECT_EQ(back->centre, skin.centre);
  EXPECT_EQ(back->scale, skin.scale);
  // The same inputs, so the same pose, to the bit.
  const PartTransforms t = RandomTransforms(12, 2);
  EXPECT_EQ(*back->Pose(t), *skin.Pose(t));
}

TEST(WireTest, TransformsInAssetUnitsAboutOtherCentresPoseTheSame) {
  const TargetSkin skin = RandomSkin(9, 11);
  const PartTransforms t = RandomTransforms(9, 12);
  const Vertices asset_rest =
      (skin.scale * skin.rest).rowwise() + skin.centre.transpose();  // the rest in asset units
  PartCentres about(9, 3);
  for (int k = 0; k < 9; ++k) about.row(k) << 0.1f * k, 1.0f - 0.05f * k, 0.3f;
  absl::StatusOr<Vertices> played =
      LbsTopK(asset_rest, skin.weights, about, skin.InAssetUnits(t, about));
  ASSERT_TRUE(played.ok()) << played.status();
  EXPECT_LT((*played - *skin.Pose(t)).cwiseAbs().maxCoeff(), 1e-5f);
}

TEST(WireTest, MalformedSkinIsRefusedNamingTheField) {
  const TargetSkin skin = RandomSkin(6, 3);
  const int n = static_cast<int>(skin.rest.rows());
  v1::PartSkin good;
  ASSERT_TRUE(SkinToProto(skin, &good).ok());
  const auto refused = [&](const v1::PartSkin& bad, int vertices, const std::string& field) {
    absl::StatusOr<TargetSkin> got = SkinFromProto(bad, vertices);
    ASSERT_FALSE(got.ok()) << field;
    EXPECT_NE(got.status().message().find(field), std::string::npos) << got.status();
  };
  refused(good, n + 1, "PartSkin.vertex_count");
  v1::PartSkin bad = good;
  bad.mutable_part_ids()->at(10) = static_cast<char>(6);  // K = 6: ids 0..5
  refused(bad, n, "PartSkin.part_ids of vertex 2 names part 6");
  bad = good;
  bad.mutable_weights()->pop_back();
  refused(bad, n, "PartSkin.weights");
  bad = good;
  bad.mutable_rest_positions()->replace(0, 4, std::string("\x00\x00\xc0\x7f", 4));  // NaN
  refused(bad, n, "PartSkin.rest_positions value 0 is not finite");
  bad = good;
  bad.set_influences(9);
  refused(bad, n, "PartSkin.influences");
  bad = good;
  bad.mutable_part_centres()->RemoveLast();
  refused(bad, n, "PartSkin.part_centres");
  bad = good;
  bad.set_scale(0);
  refused(bad, n, "PartSkin.scale");
}

// The transforms stream's promise: posing with quantised transforms stays within the error
// bound the coding was made for, on every vertex and axis, for any motion of the parts.
TEST(WireTest, QuantisedPartTransformsPoseWithinTheErrorBound) {
  const int parts = 12;
  const TargetSkin skin = RandomSkin(parts, 4);
  for (const double max_error : {1e-2, 2.5e-4, 1e-6}) {
    absl::StatusOr<v1::PartTransformCoding> coding = PartTransformCodingFor(max_error, skin);
    ASSERT_TRUE(coding.ok()) << coding.status();
    double worst = 0;
    for (uint32_t seed = 0; seed < 20; ++seed) {
      const PartTransforms exact = RandomTransforms(parts, 100 + seed);
      v1::QuantizedPartTransforms frame;
      ASSERT_TRUE(PartTransformsToProto(exact, *coding, &frame).ok());
      absl::StatusOr<PartTransforms> decoded = PartTransformsFromProto(frame, *coding, parts);
      ASSERT_TRUE(decoded.ok()) << decoded.status();
      worst = std::max(
          worst,
          static_cast<double>((*skin.Pose(*decoded) - *skin.Pose(exact)).cwiseAbs().maxCoeff()));
    }
    // Float rounding of poses ~2.5 units from the origin adds a few 1e-7.
    EXPECT_LE(worst, max_error + 1e-6) << max_error;
    // ...and the bound is not wasted: the error uses a good part of it.
    if (max_error > 1e-5) {
      EXPECT_GT(worst, 0.1 * max_error) << max_error;
    }
    std::printf("max error %g: worst %.3g, translation step %g, rotation step %g\n", max_error,
                worst, coding->translation_step(), coding->rotation_step());
  }
}

TEST(WireTest, PartTransformFramesOfTheWrongShapeAreRefused) {
  const TargetSkin skin = RandomSkin(5, 5);
  const v1::PartTransformCoding coding = *PartTransformCodingFor(1e-4, skin);
  v1::QuantizedPartTransforms frame;
  ASSERT_TRUE(PartTransformsToProto(RandomTransforms(5, 6), coding, &frame).ok());
  EXPECT_TRUE(PartTransformsFromProto(frame, coding, 5).ok());
  absl::StatusOr<PartTransforms> wrong_k = PartTransformsFromProto(frame, coding, 6);
  ASSERT_FALSE(wrong_k.ok());
  EXPECT_NE(wrong_k.status().message().find("6 parts need 18 and 24"), std::string::npos)
      << wrong_k.status();
  v1::PartTransformCoding zero = coding;
  zero.set_rotation_step(0);
  EXPECT_FALSE(PartTransformsFromProto(frame, zero, 5).ok());
  PartTransforms far = RandomTransforms(5, 7);
  far.translations[2].x() = 1e30f;
  absl::Status s = PartTransformsToProto(far, coding, &frame);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("part 2: translation component 0"), std::string::npos) << s;
  EXPECT_FALSE(PartTransformCodingFor(0, skin).ok());
  EXPECT_FALSE(PartTransformCodingFor(std::numeric_limits<double>::quiet_NaN(), skin).ok());
}

}  // namespace
}  // namespace rigless::wire
