#include "wire/wire.h"

#include <gtest/gtest.h>

#include <limits>

#include "google/rpc/status.pb.h"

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

}  // namespace
}  // namespace rigless::wire
