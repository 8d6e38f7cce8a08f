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
