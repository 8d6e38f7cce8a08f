#include "core/io/bvh_body.h"

#include <gtest/gtest.h>

#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

constexpr char kArm[] = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Arm
    {
      OFFSET 5 0 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 6 0 0
      }
    }
  }
  JOINT Knot
  {
    OFFSET 0 0 0
    CHANNELS 3 Zrotation Xrotation Yrotation
  }
}
MOTION
Frames: 3
Frame Time: 0.1
0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
1 2 3 10 20 30 -40 15 5 60 0 0 0 0 0
-1 0 2 90 0 0 0 90 0 -30 45 10 0 0 0
)";

// Each bone's prism follows its skeleton exactly: the centres of its end rings are the
// world positions of the bone's two ends at every frame, and it keeps its rest shape.
void ExpectBodyFollowsSkeleton(const BvhMotion& motion, const BvhBody& body, float tolerance) {
  for (int frame = 0; frame < motion.num_frames(); frame += std::max(1, motion.num_frames() / 7)) {
    const std::vector<Eigen::Isometry3f> world = *ForwardKinematics(motion, frame);
    const Vertices posed = *PoseBvhBody(motion, body, frame);
    for (const BvhBody::Bone& bone : body.bones) {
      const Eigen::Isometry3f map = world[bone.joint] * body.rest_world[bone.joint].inverse();
      Eigen::Vector3f first = Eigen::Vector3f::Zero(), last = Eigen::Vector3f::Zero();
      for (int s = 0; s < 8; ++s) {
        first += posed.row(bone.first_vertex + s).transpose() / 8;
        last += posed.row(bone.first_vertex + 16 + s).transpose() / 8;
      }
      EXPECT_LT((first - map * bone.start).norm(), tolerance) << "frame " << frame;
      EXPECT_LT((last - map * bone.end).norm(), tolerance) << "frame " << frame;
      // The start is the joint the bone is bound to.
      EXPECT_LT((first - world[bone.joint].translation()).norm(), tolerance);
      for (int v = bone.first_vertex; v < bone.first_vertex + 26; ++v) {
        EXPECT_EQ(body.vertex_joint[v], bone.joint);
      }
    }
  }
}

TEST(BvhBodyTest, PrismsFollowTheSkeletonExactly) {
  const BvhMotion motion = *ParseBvh(kArm, "arm.bvh");
  const absl::StatusOr<BvhBody> body = BuildBvhBody(motion);
  ASSERT_TRUE(body.ok()) << body.status();
  // Hips->Spine, Spine->Arm, Arm->end site; the zero-length Knot gets no prism.
  ASSERT_EQ(body->bones.size(), 3u);
  EXPECT_EQ(body->rest.num_vertices(), 3 * 26);
  EXPECT_EQ(body->rest.num_faces(), 3 * 48);
  EXPECT_EQ(body->bones[2].joint, motion.FindJoint("Arm"));
  ExpectBodyFollowsSkeleton(motion, *body, 1e-4f);
  // Radius: 0.18 of the length, within [0.012, 0.06] of the height (10).
  const Eigen::Vector3f ring = body->rest.vertices.row(body->bones[0].first_vertex).transpose();
  EXPECT_NEAR((ring - body->bones[0].start).norm(), 0.6f, 1e-5f);
}

TEST(BvhBodyTest, MocapFilesGetABody) {
  RIGLESS_REQUIRE_SHARED();
  for (const char* name : {"01_01.bvh", "Boxing_Toes.bvh"}) {
    const absl::StatusOr<BvhMotion> motion =
        ReadBvh(*testing::SharedDir() / "assets/mocap-bvh" / name);
    ASSERT_TRUE(motion.ok()) << motion.status();
    const absl::StatusOr<BvhBody> body = BuildBvhBody(*motion);
    ASSERT_TRUE(body.ok()) << body.status();
    EXPECT_GT(body->bones.size(), 15u) << name;
    const float height =
        body->rest.vertices.col(1).maxCoeff() - body->rest.vertices.col(1).minCoeff();
    ExpectBodyFollowsSkeleton(*motion, *body, 1e-4f * height);
  }
}

TEST(BvhBodyTest, ErrorsNameTheLimit) {
  const BvhMotion motion = *ParseBvh(kArm, "arm.bvh");
  BvhBodyOptions options;
  options.radius_of_length = 0;
  EXPECT_FALSE(BuildBvhBody(motion, options).ok());
  options = {};
  options.min_length_of_height = 10;
  EXPECT_EQ(BuildBvhBody(motion, options).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PoseBvhBody(motion, *BuildBvhBody(motion), 3).status().code(),
            absl::StatusCode::kOutOfRange);
}

}  // namespace
}  // namespace rigless
