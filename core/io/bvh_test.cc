#include "core/io/bvh.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cctype>
#include <filesystem>
#include <string>

#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

using ::testing::HasSubstr;

constexpr char kTinyBvh[] =
    "HIERARCHY\n"
    "ROOT Hips\n"
    "{\n"
    "  OFFSET 0 0 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Chest\n"
    "  {\n"
    "    OFFSET 0 10 0\n"
    "    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n"
    "    {\n"
    "      OFFSET 0 5 0\n"
    "    }\n"
    "  }\n"
    "  JOINT Leg {\n"
    "    OFFSET 2 0 0\n"
    "    CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "    End Site\n"
    "    {\n"
    "      OFFSET 0 -8 0\n"
    "    }\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames: 2\n"
    "Frame Time: 0.04\n"
    "0 0 0 0 0 0 0 0 0 0 0 0\n"
    "1 2 3 90 0 0 90 90 0 90 0 90\n";

// Replaces the first occurrence of `from` in the tiny file.
std::string TinyWith(const std::string& from, const std::string& to) {
  std::string text = kTinyBvh;
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return text.replace(at, from.size(), to);
}

void ExpectNear(const Eigen::Vector3f& actual, const Eigen::Vector3f& expected) {
  EXPECT_LT((actual - expected).norm(), 1e-5f)
      << "actual " << actual.transpose() << ", expected " << expected.transpose();
}

TEST(BvhTest, ParsesHierarchyChannelsAndFrames) {
  absl::StatusOr<BvhMotion> motion = ParseBvh(kTinyBvh, "tiny.bvh");
  ASSERT_TRUE(motion.ok()) << motion.status();
  ASSERT_EQ(motion->joints.size(), 3u);
  EXPECT_EQ(motion->joints[0].name, "Hips");
  EXPECT_EQ(motion->joints[0].parent, -1);
  EXPECT_EQ(motion->joints[1].name, "Chest");
  EXPECT_EQ(motion->joints[1].parent, 0);
  EXPECT_EQ(motion->joints[2].name, "Leg");
  EXPECT_EQ(motion->joints[2].parent, 0);
  EXPECT_EQ(motion->joints[1].offset, Eigen::Vector3f(0, 10, 0));
  EXPECT_EQ(motion->joints[0].channels,
            (std::vector<BvhChannel>{BvhChannel::kXPosition, BvhChannel::kYPosition,
                                     BvhChannel::kZPosition, BvhChannel::kZRotation,
                                     BvhChannel::kXRotation, BvhChannel::kYRotation}));
  EXPECT_EQ(motion->joints[2].channels,
            (std::vector<BvhChannel>{BvhChannel::kXRotation, BvhChannel::kYRotation,
                                     BvhChannel::kZRotation}));
  EXPECT_EQ(motion->joints[0].first_channel, 0);
  EXPECT_EQ(motion->joints[1].first_channel, 6);
  EXPECT_EQ(motion->joints[2].first_channel, 9);
  ASSERT_EQ(motion->joints[2].end_sites.size(), 1u);
  EXPECT_EQ(motion->joints[2].end_sites[0], Eigen::Vector3f(0, -8, 0));
  EXPECT_TRUE(motion->joints[0].end_sites.empty());
  EXPECT_EQ(motion->num_channels, 12);
  EXPECT_EQ(motion->num_frames(), 2);
  EXPECT_DOUBLE_EQ(motion->frame_time, 0.04f);
  EXPECT_NEAR(motion->fps(), 25.0, 1e-5);
  EXPECT_EQ(motion->frames(1, 6), 90.0f);
  EXPECT_EQ(motion->FindJoint("Leg"), 2);
  EXPECT_EQ(motion->FindJoint("Arm"), -1);
}

TEST(BvhTest, ForwardKinematicsAppliesRotationsInFileOrderAndComposesParents) {
  absl::StatusOr<BvhMotion> motion = ParseBvh(kTinyBvh, "tiny.bvh");
  ASSERT_TRUE(motion.ok()) << motion.status();

  absl::StatusOr<std::vector<Eigen::Isometry3f>> rest = ForwardKinematics(*motion, 0);
  ASSERT_TRUE(rest.ok()) << rest.status();
  ExpectNear((*rest)[1].translation(), {0, 10, 0});
  ExpectNear((*rest)[2] * motion->joints[2].end_sites[0], {2, -8, 0});

  // Frame 1 (worked by hand): Hips at (1,2,3) turned 90° about Z; Chest has
  // Z=90 then X=90 (Rz·Rx); Leg lists X before Z, so X=90, Z=90 gives Rx·Rz.
  absl::StatusOr<std::vector<Eigen::Isometry3f>> world = ForwardKinematics(*motion, 1);
  ASSERT_TRUE(world.ok()) << world.status();
  ExpectNear((*world)[0].translation(), {1, 2, 3});
  ExpectNear((*world)[1].translation(), {-9, 2, 3});
  ExpectNear((*world)[1] * motion->joints[1].end_sites[0], {-9, 2, 8});
  ExpectNear((*world)[2].translation(), {1, 4, 3});
  // With the opposite order (Rz·Rx) the leg tip would be at (1, 4, -5).
  ExpectNear((*world)[2] * motion->joints[2].end_sites[0], {1, 12, 3});
}

TEST(BvhTest, RestPoseIgnoresChannelValues) {
  absl::StatusOr<BvhMotion> motion = ParseBvh(kTinyBvh, "tiny.bvh");
  ASSERT_TRUE(motion.ok()) << motion.status();
  const std::vector<Eigen::Isometry3f> rest = RestPoseTransforms(*motion);
  ASSERT_EQ(rest.size(), 3u);
  ExpectNear(rest[2].translation(), {2, 0, 0});
  EXPECT_TRUE(rest[2].linear().isIdentity());
}

TEST(BvhTest, FrameOutOfRangeIsOutOfRange) {
  absl::StatusOr<BvhMotion> motion = ParseBvh(kTinyBvh, "tiny.bvh");
  ASSERT_TRUE(motion.ok()) << motion.status();
  EXPECT_EQ(ForwardKinematics(*motion, 2).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(ForwardKinematics(*motion, -1).status().code(), absl::StatusCode::kOutOfRange);
}

// A skeleton-only file ("Frames: 0") is valid: its rest pose is all it has, and there is
// no frame 0 to pose.
TEST(BvhTest, ZeroFramesIsASkeletonWithoutFrames) {
  absl::StatusOr<BvhMotion> motion =
      ParseBvh(TinyWith("Frames: 2\nFrame Time: 0.04\n0 0 0 0 0 0 0 0 0 0 0 0\n"
                        "1 2 3 90 0 0 90 90 0 90 0 90\n",
                        "Frames: 0\nFrame Time: 0.04\n"),
               "skeleton.bvh");
  ASSERT_TRUE(motion.ok()) << motion.status();
  EXPECT_EQ(motion->num_frames(), 0);
  EXPECT_EQ(RestPoseTransforms(*motion).size(), 3u);
  EXPECT_EQ(ForwardKinematics(*motion, 0).status().code(), absl::StatusCode::kOutOfRange);
}

TEST(BvhTest, LinesAfterTheDeclaredFramesAreIgnored) {
  absl::StatusOr<BvhMotion> motion = ParseBvh(std::string(kTinyBvh) + "5 5 5\n", "tiny.bvh");
  ASSERT_TRUE(motion.ok()) << motion.status();
  EXPECT_EQ(motion->num_frames(), 2);
}

TEST(BvhTest, CrlfLineEndsAndTabsAreAccepted) {
  std::string text;
  for (char c : std::string(kTinyBvh)) {
    if (c == '\n') text += "\r";
    text += c == ' ' ? '\t' : c;
  }
  absl::StatusOr<BvhMotion> motion = ParseBvh(text, "crlf.bvh");
  ASSERT_TRUE(motion.ok()) << motion.status();
  EXPECT_EQ(motion->joints[1].name, "Chest");
  EXPECT_EQ(motion->frames(1, 11), 90.0f);
}

struct MalformedCase {
  std::string name;
  std::string text;
  std::string message;  // expected substring, starting with the line number
};

void PrintTo(const MalformedCase& c, std::ostream* os) { *os << c.name; }

class BvhMalformedTest : public ::testing::TestWithParam<MalformedCase> {};

TEST_P(BvhMalformedTest, FailsWithLineNumberAndReason) {
  absl::StatusOr<BvhMotion> motion = ParseBvh(GetParam().text, "bad.bvh");
  ASSERT_FALSE(motion.ok());
  EXPECT_EQ(motion.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(motion.status().message()), HasSubstr("bad.bvh:" + GetParam().message));
}

INSTANTIATE_TEST_SUITE_P(
    Cases, BvhMalformedTest,
    ::testing::Values(
        MalformedCase{"NoHierarchy", "ROOT Hips\n", "1: expected HIERARCHY, found 'ROOT'"},
        MalformedCase{"MissingOffset", TinyWith("    OFFSET 0 10 0\n", ""),
                      "8: expected OFFSET, found 'CHANNELS'"},
        MalformedCase{"BadOffsetNumber", TinyWith("OFFSET 0 10 0", "OFFSET 0 ten 0"),
                      "8: expected an OFFSET coordinate (a finite number), found 'ten'"},
        MalformedCase{"UnknownChannel",
                      TinyWith("Xrotation Yrotation Zrotation", "Xrotation Wrotation Zrotation"),
                      "17: unknown channel 'Wrotation' of joint 'Leg'"},
        MalformedCase{"RepeatedChannel",
                      TinyWith("CHANNELS 3 Zrotation Xrotation Yrotation",
                               "CHANNELS 3 Zrotation Xrotation Zrotation"),
                      "9: joint 'Chest' lists channel Zrotation twice"},
        MalformedCase{"TooManyChannels", TinyWith("CHANNELS 3 Z", "CHANNELS 7 Z"),
                      "9: joint 'Chest' declares 7 channels"},
        MalformedCase{"MissingClosingBrace", TinyWith("  }\n  JOINT Leg", "  JOINT Leg"),
                      "23: MOTION before joint 'Hips' was closed"},
        MalformedCase{"ExtraBrace", TinyWith("}\nMOTION", "}\n}\nMOTION"),
                      "24: '}' without a matching '{'"},
        MalformedCase{"DuplicateName", TinyWith("JOINT Leg", "JOINT Chest"),
                      "15: joint name 'Chest' is used twice (first on line 6)"},
        MalformedCase{"RootInsideJoint", TinyWith("JOINT Leg", "ROOT Leg"),
                      "15: ROOT inside another joint"},
        MalformedCase{"ShortFrameLine", TinyWith("1 2 3 90 0 0 90 90 0 90 0 90", "1 2 3 90"),
                      "28: frame 1 has 4 values, the HIERARCHY declares 12 channels"},
        MalformedCase{"LongFrameLine",
                      TinyWith("0 0 0 0 0 0 0 0 0 0 0 0", "0 0 0 0 0 0 0 0 0 0 0 0 0"),
                      "27: frame 0 has more than the 12 values"},
        MalformedCase{"NonNumericValue", TinyWith("1 2 3 90", "1 2 x 90"),
                      "28: frame 1 value 2 is 'x', not a finite number"},
        MalformedCase{"NanValue", TinyWith("1 2 3 90", "1 2 nan 90"),
                      "28: frame 1 value 2 is 'nan'"},
        MalformedCase{"TruncatedFrames", TinyWith("Frames: 2", "Frames: 3"),
                      "28: file ends after 2 of the 3 frames"},
        MalformedCase{"ZeroFrameTime", TinyWith("Frame Time: 0.04", "Frame Time: 0"),
                      "26: frame time must be positive"},
        MalformedCase{"HugeFrameCount", TinyWith("Frames: 2", "Frames: 2000000000"),
                      "28: file ends after 2 of the 2000000000 frames"}),
    [](const ::testing::TestParamInfo<MalformedCase>& info) { return info.param.name; });

TEST(BvhTest, MissingFileIsNotFound) {
  absl::StatusOr<BvhMotion> motion = ReadBvh("/nonexistent/walk.bvh");
  EXPECT_EQ(motion.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(motion.status().message()), HasSubstr("/nonexistent/walk.bvh"));
}

struct SharedBvh {
  const char* file;
  int joints;
  int channels;
  int frames;
  double fps;
};

class BvhSharedTest : public ::testing::TestWithParam<SharedBvh> {};

TEST_P(BvhSharedTest, MatchesAssetTableAndKeepsBoneLengths) {
  RIGLESS_REQUIRE_SHARED();
  const SharedBvh& expected = GetParam();
  absl::StatusOr<BvhMotion> motion =
      ReadBvh(*rigless::testing::SharedDir() / "assets" / "mocap-bvh" / expected.file);
  ASSERT_TRUE(motion.ok()) << motion.status();
  EXPECT_EQ(static_cast<int>(motion->joints.size()), expected.joints);
  EXPECT_EQ(motion->num_channels, expected.channels);
  EXPECT_EQ(motion->num_frames(), expected.frames);
  EXPECT_NEAR(motion->fps(), expected.fps, 0.01);
  EXPECT_EQ(motion->joints[0].name, "Hips");
  EXPECT_EQ(motion->joints[0].parent, -1);

  // Rotations never stretch bones: joints without position channels stay at
  // |offset| from their parent in every sampled frame; the root follows its
  // position channels.
  for (int frame = 0; frame < motion->num_frames(); frame += 97) {
    absl::StatusOr<std::vector<Eigen::Isometry3f>> world = ForwardKinematics(*motion, frame);
    ASSERT_TRUE(world.ok()) << world.status();
    const Eigen::Vector3f root_position =
        motion->joints[0].offset + motion->frames.row(frame).head<3>().transpose();
    ExpectNear((*world)[0].translation(), root_position);
    for (size_t j = 1; j < motion->joints.size(); ++j) {
      const BvhJoint& joint = motion->joints[j];
      const float length =
          ((*world)[j].translation() - (*world)[joint.parent].translation()).norm();
      EXPECT_NEAR(length, joint.offset.norm(), 1e-4f * (1 + joint.offset.norm()))
          << joint.name << " frame " << frame;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Assets, BvhSharedTest,
                         ::testing::Values(SharedBvh{"01_01.bvh", 31, 96, 2752, 120},
                                           SharedBvh{"01_03.bvh", 31, 96, 4511, 120},
                                           SharedBvh{"Boxing_Toes.bvh", 21, 66, 3069, 100}),
                         [](const ::testing::TestParamInfo<SharedBvh>& info) {
                           std::string name = info.param.file;
                           for (char& c : name) {
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return name;
                         });

}  // namespace
}  // namespace rigless
