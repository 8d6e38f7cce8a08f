// The BVH motion-capture parser (core/io/bvh.h) on untrusted text: ReadBvh is what the
// training data pipeline (training/native) runs on .bvh files; the CLI's .bvh sources go
// through assimp instead (character_fuzzer covers those).
//
// Invariants checked beyond "no crash" (bvh.h's promises):
//   * at least one joint, parents precede children, names unique, channels 0..6 without
//     repeats, first_channel columns consistent with num_channels;
//   * frames is num_frames x num_channels with finite values, frame_time > 0;
//   * ForwardKinematics of the first and last frame (when there are frames) and
//     RestPoseTransforms give one transform per joint; frame -1 and num_frames are
//     OUT_OF_RANGE (so a file with "Frames: 0" has no frame 0).
#include <cstddef>
#include <cstdint>
#include <set>
#include <string>
#include <string_view>

#include "core/io/bvh.h"
#include "fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<rigless::BvhMotion> parsed = rigless::ParseBvh(text, "fuzz.bvh");
  if (!parsed.ok()) return 0;
  const rigless::BvhMotion& m = *parsed;

  const int joints = static_cast<int>(m.joints.size());
  FUZZ_CHECK(joints > 0, "no joints");
  std::set<std::string_view> names;
  int column = 0;
  for (int j = 0; j < joints; ++j) {
    const rigless::BvhJoint& joint = m.joints[j];
    FUZZ_CHECK(joint.parent >= -1 && joint.parent < j, "joint %d has parent %d", j, joint.parent);
    FUZZ_CHECK(names.insert(joint.name).second, "joint name '%s' repeats", joint.name.c_str());
    FUZZ_CHECK(joint.channels.size() <= 6, "joint %d has %zu channels", j, joint.channels.size());
    std::set<rigless::BvhChannel> seen(joint.channels.begin(), joint.channels.end());
    FUZZ_CHECK(seen.size() == joint.channels.size(), "joint %d repeats a channel", j);
    FUZZ_CHECK(joint.first_channel == column, "joint %d's first channel is %d, expected %d", j,
               joint.first_channel, column);
    column += static_cast<int>(joint.channels.size());
  }
  FUZZ_CHECK(column == m.num_channels, "joints have %d channels, num_channels is %d", column,
             m.num_channels);
  FUZZ_CHECK(m.frames.cols() == m.num_channels, "frames have %td columns for %d channels",
             static_cast<ptrdiff_t>(m.frames.cols()), m.num_channels);
  FUZZ_CHECK(m.frame_time > 0, "frame time %g", m.frame_time);
  FUZZ_CHECK(m.frames.allFinite(), "a frame value is not finite");

  // "Frames: 0" is a valid skeleton-only file (its rest pose is all there is), so the
  // first and last frame are checked only when there are frames.
  for (int frame : {0, m.num_frames() - 1}) {
    if (m.num_frames() == 0) break;
    absl::StatusOr<std::vector<Eigen::Isometry3f>> world = rigless::ForwardKinematics(m, frame);
    FUZZ_CHECK(world.ok() && static_cast<int>(world->size()) == joints,
               "ForwardKinematics of frame %d failed or has the wrong size", frame);
  }
  FUZZ_CHECK(!rigless::ForwardKinematics(m, -1).ok(), "frame -1 accepted");
  FUZZ_CHECK(!rigless::ForwardKinematics(m, m.num_frames()).ok(), "frame num_frames accepted");
  FUZZ_CHECK(static_cast<int>(rigless::RestPoseTransforms(m).size()) == joints,
             "RestPoseTransforms has the wrong size");
  return 0;
}
