// assimp-based character import as the CLI runs it: `rigless retarget --source walk.glb`
// and `--target knight.fbx` (any non-OBJ/PLY/OFF/STL file), `rigless skinning` and
// `rigless info` call LoadCharacter (core/io/character.h), then pose the source clip
// (PoseAtTime) frame by frame. The fuzzer uses LoadCharacterFromMemory, which shares
// everything after assimp's import with LoadCharacter.
//
// Input: the first byte picks the extension assimp is told (kCharacterFormats, byte %
// 11: glTF/GLB, FBX, COLLADA, DirectX, B3D, IQM, MD5, SMD, OGRE XML, BVH); the rest is the
// file's content. assimp falls back to sniffing the content when the hint is wrong.
//
// Invariants checked beyond "no crash" (character.h's promises):
//   * the rest mesh has >= 1 face and every index in [0, N);
//   * weights are N x J, non-negative, rows summing to 1;
//   * every skeleton vector has J entries, parents[j] < j, joint names unique;
//   * every clip has J tracks, key times ascending and one value per time;
//   * PoseAtTime of the first clip gives N x 3 positions.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <set>
#include <string>

#include "core/io/character.h"
#include "fuzz/fuzz_util.h"

namespace {

template <typename Values>
void CheckKeys(const std::vector<double>& times, const Values& values, int clip, int joint,
               const char* what) {
  FUZZ_CHECK(times.size() == values.size(), "clip %d joint %d: %zu %s times, %zu values", clip,
             joint, times.size(), what, values.size());
  for (size_t k = 1; k < times.size(); ++k) {
    FUZZ_CHECK(!(times[k] < times[k - 1]), "clip %d joint %d: %s key %zu at %g before %g", clip,
               joint, what, k, times[k], times[k - 1]);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  rigless::fuzz::FuzzReader in(data, size);
  const char* ext = rigless::fuzz::kCharacterFormats[in.U8() % rigless::fuzz::kNumCharacterFormats];
  absl::StatusOr<rigless::Character> loaded =
      rigless::LoadCharacterFromMemory(in.Rest(), ext, "fuzz");
  if (!loaded.ok()) return 0;
  const rigless::Character& c = *loaded;

  const int n = c.rest.num_vertices();
  const int j = c.skeleton.num_joints();
  FUZZ_CHECK(n > 0 && c.rest.num_faces() > 0, "%s: rest mesh has %d vertices, %d faces", ext, n,
             c.rest.num_faces());
  for (int f = 0; f < c.rest.num_faces(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int v = c.rest.faces(f, k);
      FUZZ_CHECK(v >= 0 && v < n, "%s: face %d corner %d is %d, outside [0, %d)", ext, f, k, v, n);
    }
  }
  FUZZ_CHECK(j > 0, "%s: no joints", ext);
  FUZZ_CHECK(c.weights.rows() == n && c.weights.cols() == j, "%s: weights %td x %td for %d x %d",
             ext, static_cast<ptrdiff_t>(c.weights.rows()),
             static_cast<ptrdiff_t>(c.weights.cols()), n, j);
  for (int i = 0; i < n; ++i) {
    const float sum = c.weights.row(i).sum();
    FUZZ_CHECK(c.weights.row(i).minCoeff() >= 0 && std::abs(sum - 1) < 1e-3f,
               "%s: weights of vertex %d sum to %g (min %g)", ext, i, sum,
               c.weights.row(i).minCoeff());
  }
  const rigless::Skeleton& s = c.skeleton;
  FUZZ_CHECK(
      s.parents.size() == static_cast<size_t>(j) && s.rest_local.size() == s.parents.size() &&
          s.inverse_bind.size() == s.parents.size() && s.root_offset.size() == s.parents.size() &&
          s.node_translation.size() == s.parents.size() &&
          s.node_rotation.size() == s.parents.size() && s.node_scale.size() == s.parents.size(),
      "%s: skeleton vectors disagree on the joint count %d", ext, j);
  std::set<std::string> names;
  for (int k = 0; k < j; ++k) {
    FUZZ_CHECK(s.parents[k] >= -1 && s.parents[k] < k, "%s: joint %d has parent %d", ext, k,
               s.parents[k]);
    FUZZ_CHECK(names.insert(s.joint_names[k]).second, "%s: joint name '%s' repeats", ext,
               s.joint_names[k].c_str());
  }
  for (size_t clip = 0; clip < c.clips.size(); ++clip) {
    const rigless::AnimationClip& a = c.clips[clip];
    FUZZ_CHECK(a.tracks.size() == static_cast<size_t>(j),
               "%s: clip %zu has %zu tracks for %d joints", ext, clip, a.tracks.size(), j);
    for (int k = 0; k < j; ++k) {
      const rigless::JointTrack& t = a.tracks[k];
      CheckKeys(t.translation_times, t.translations, static_cast<int>(clip), k, "translation");
      CheckKeys(t.rotation_times, t.rotations, static_cast<int>(clip), k, "rotation");
      CheckKeys(t.scale_times, t.scales, static_cast<int>(clip), k, "scale");
    }
  }
  if (!c.clips.empty()) {
    const rigless::AnimationClip& a = c.clips[0];
    for (double t : {a.start_s, a.start_s + 0.5 * (a.duration_s - a.start_s), a.duration_s}) {
      const rigless::Vertices posed = rigless::PoseAtTime(c, 0, t);
      FUZZ_CHECK(posed.rows() == n, "%s: PoseAtTime gives %td rows for %d vertices", ext,
                 static_cast<ptrdiff_t>(posed.rows()), n);
    }
  }
  return 0;
}
