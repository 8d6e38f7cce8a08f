// A body for a motion-capture skeleton, so that a BVH file (a skeleton and its motion, no
// mesh) can drive a target like any animated character.
//
// Every bone — parent joint origin to child joint origin, and joint to End Site — becomes
// an octagonal prism along it (rings at both ends and the middle, capped), rigidly bound to
// the joint at the bone's start: the joint whose rotation turns that bone. Its radius is
// radius_of_length × the bone's length, clamped to [min, max]_radius_of_height × the rest
// skeleton's height (Y extent of its joint origins and end sites). Bones shorter than
// min_length_of_height × the height (CMU's zero-offset hip and back joints) get none.
// Posing is exact rigid motion: vertex v of a bone on joint j is, at frame f,
//   world_f(j) · world_rest(j)⁻¹ · rest_v.
// The rest pose is every channel at zero (the OFFSETs: CMU files' T-pose).
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/io/bvh.h"

namespace rigless {

struct BvhBodyOptions {
  float radius_of_length = 0.18f;
  float min_radius_of_height = 0.012f;
  float max_radius_of_height = 0.06f;
  float min_length_of_height = 0.01f;
};

struct BvhBody {
  Mesh rest;                                  // the prisms at the rest pose, file units
  std::vector<int> vertex_joint;              // per vertex: the joint it moves with
  std::vector<Eigen::Isometry3f> rest_world;  // per joint: world transform at rest
  // Per bone: the joint it is bound to, the rest positions of its two ends, and its
  // vertices [first_vertex, first_vertex + 26).
  struct Bone {
    int joint;
    Eigen::Vector3f start, end;
    int first_vertex;
  };
  std::vector<Bone> bones;
};

// Errors: InvalidArgument if the skeleton has no bone long enough to get a prism (names
// the file's height) or an option is not positive.
absl::StatusOr<BvhBody> BuildBvhBody(const BvhMotion& motion, const BvhBodyOptions& options = {});

// The body at `frame` (rows as body.rest). Errors: those of ForwardKinematics.
absl::StatusOr<Vertices> PoseBvhBody(const BvhMotion& motion, const BvhBody& body, int frame);

}  // namespace rigless
