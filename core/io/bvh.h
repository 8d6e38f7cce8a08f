// Biovision Hierarchy (BVH) motion capture: skeleton, per-frame channel values
// and forward kinematics.
//
// Conventions (those of the Biovision format as read by common tools):
//   * A joint's local transform is
//       Translation(offset + position channels) * R(first rotation channel)
//                                               * R(second) * R(third)
//     i.e. the rotation channels are multiplied in the order the file lists
//     them ("Zrotation Xrotation Yrotation" gives Rz * Rx * Ry), where R(c) is
//     the right-handed rotation about the X, Y or Z axis by the channel value in
//     degrees. Position channels add to the offset on their axis whatever their
//     order in the list.
//   * A joint's world transform is its parent's world transform times its local
//     transform; a root's world transform is its local transform.
//   * Lengths are in the file's units (CMU: ~inches, ×0.056444 gives metres).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "core/base/matrix.h"

namespace rigless {

enum class BvhChannel : uint8_t {
  kXPosition,
  kYPosition,
  kZPosition,
  kXRotation,
  kYRotation,
  kZRotation,
};

struct BvhJoint {
  std::string name;  // as in the file, unique within the skeleton
  int parent = -1;   // index into BvhMotion::joints, -1 for a ROOT
  // Origin of this joint in its parent's frame, file units.
  Eigen::Vector3f offset = Eigen::Vector3f::Zero();
  std::vector<BvhChannel> channels;  // in file order; 0 to 6, no repeats
  int first_channel = 0;             // column of channels[0] in BvhMotion::frames
  // Offsets of this joint's "End Site" children (bone tips), in this joint's
  // frame; usually empty or one.
  std::vector<Eigen::Vector3f> end_sites;
};

// A parsed BVH file. Plain value; immutable use is safe from many threads.
struct BvhMotion {
  // File (depth-first) order: every parent precedes its children. End Sites are
  // not joints (see BvhJoint::end_sites).
  std::vector<BvhJoint> joints;
  int num_channels = 0;
  double frame_time = 0;  // seconds per frame, > 0
  BvhFrames frames;       // num_frames() × num_channels

  int num_frames() const { return static_cast<int>(frames.rows()); }
  double fps() const { return 1.0 / frame_time; }
  // Index of the joint called `name`, or -1.
  int FindJoint(std::string_view name) const;
};

// Parses BVH text. `source_name` (usually the file path) starts every error
// message, followed by the 1-based line number:
//   "walk.bvh:12: expected OFFSET, found 'CHANNELS'".
// Errors (INVALID_ARGUMENT): unexpected or missing keywords, unbalanced braces,
// unknown or repeated channels, duplicate joint names, no joints, a frame line
// with the wrong number of values, non-numeric or non-finite values, fewer
// frame lines than "Frames:" declares, a frame time that is not positive, or a
// declared size that the text is too short to hold. Lines after the declared
// number of frames are ignored ("Frames:" is authoritative; some exporters
// write one extra line). One frame is one line.
absl::StatusOr<BvhMotion> ParseBvh(std::string_view text, std::string_view source_name);

// Reads and parses a .bvh file. NOT_FOUND if it does not exist, otherwise as
// ParseBvh with the path as source name.
absl::StatusOr<BvhMotion> ReadBvh(const std::filesystem::path& path);

// World transform of every joint (index as in motion.joints) at `frame`.
// OUT_OF_RANGE if frame is not in [0, num_frames()).
absl::StatusOr<std::vector<Eigen::Isometry3f>> ForwardKinematics(const BvhMotion& motion,
                                                                 int frame);

// World transforms with every channel at zero: the skeleton as the OFFSETs
// define it.
std::vector<Eigen::Isometry3f> RestPoseTransforms(const BvhMotion& motion);

}  // namespace rigless
