// Writing an animated mesh (one vertex array per frame, shared faces) as a
// binary glTF 2.0 file (.glb) that any glTF viewer plays back: Blender,
// three.js / <model-viewer>, gltf-viewer, Windows 3D Viewer, assimp.
//
// Why morph targets: rigless outputs vertices, not a skeleton, so the only
// portable glTF representation of "these vertices at frame i" is one morph
// target per frame and an animation that switches between them.
//
// File layout (what a reader or a test may rely on):
//   * One scene, one node (name = options.name) holding one mesh
//     (name = options.name) with one triangle primitive, default material.
//   * Base attributes: POSITION = frames[0] (rest.vertices when `frames` is
//     empty) and, if options.include_normals, NORMAL = area-weighted vertex
//     normals of that frame. Indices = rest.faces as UNSIGNED_INT, in order.
//   * Morph target i (i = 0 .. frames.size()-1) holds POSITION deltas
//     frames[i] − base (target 0 is all zeros) and, with normals, NORMAL deltas
//     normal_i − base normal. mesh.extras.targetNames = ["frame_0000", ...]
//     (Blender names its shape keys after it). mesh.weights is one-hot on
//     target 0, so a viewer that does not play animations shows frame 0.
//   * One animation (name = options.name) with one channel on the node's
//     "weights": keyframe i at t = i / frames_per_second, STEP interpolation,
//     output = frames.size() weight vectors, vector i one-hot on target i.
//     The clip lasts (frames.size() − 1) / frames_per_second seconds.
//     No animation is written when `frames` is empty.
//   * Each POSITION accessor (base and targets) has exact float min/max, as the
//     spec requires; one buffer view per accessor; all chunks and views are
//     4-byte aligned, the JSON chunk padded with spaces, BIN with zeros.
//
// Exactness: decoding base + 1.0 × delta_i in float (what a viewer does at
// weight 1) gives frames[i] bit for bit whenever some float delta can: always
// when frames[i] − base is exact in float (e.g. each coordinate within a
// factor of two of the base's, or all data on a coarse binary grid). Otherwise
// the delta is the one whose sum lands nearest frames[i], within one ulp of
// the delta; this happens where a coordinate crosses zero between frame 0 and
// frame i, since the base then has coarser float spacing than the frame.
//
// Normals: per frame, a vertex's normal is the normalised sum of the
// (area-weighted) normals of the faces using it, faces counter-clockwise seen
// from outside. A vertex whose sum is zero (unused, or only in degenerate
// faces) gets +Y, since glTF requires unit normals.
//
// Size and memory: every frame is a full copy of the vertex data, so a file is
//   bytes ≈ 12·V·(F+1)            positions (base + F targets)
//         + 12·V·(F+1)            normals, if include_normals
//         + 12·T + 4·F + 4·F²     indices, key times, one-hot weights
//         + ~470·F + 1 KiB        JSON
// for V vertices, T triangles and F frames; i.e. about 24·V·F bytes with
// normals. Examples: 1,024 vertices (1,922 triangles), 24 frames = 651 KB
// (340 KB without normals); 7,500 vertices at 30 fps for one minute ≈ 337 MB.
// Encoding holds the file in memory once, plus the JSON and one frame's
// deltas and normals. The 4·F² weights term dominates only past ~6·V frames.
// Files over options.max_bytes (default and cap 2^31 bytes: half of what GLB's
// 32-bit length field allows, to stay clear of readers with signed 32-bit
// sizes) are refused, before the buffers are allocated unless only the JSON
// tips them over.
//
// Viewers differ in how many morph targets they play; three.js keeps all
// targets of a mesh in one texture array, which most GPUs cap at 2,048 layers,
// so clips longer than ~2,000 frames may need splitting for the web.
//
// Thread safety: functions touch only their arguments; they may run
// concurrently.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

// The largest .glb EncodeAnimatedGlb produces: 2^31 bytes.
inline constexpr int64_t kMaxGlbBytes = int64_t{1} << 31;

struct AnimatedMeshOptions {
  // Name of the node, the mesh and the animation (what viewers list). Invalid
  // UTF-8 is replaced by U+FFFD.
  std::string name = "rigless";
  // Playback rate: frame i is shown from t = i / frames_per_second on. Must be
  // finite and > 0.
  double frames_per_second = 30;
  // Writes NORMAL (base and per-target deltas). Without normals the file is
  // half the size, and viewers compute flat normals themselves.
  bool include_normals = true;
  // Refuse to encode a file larger than this (a server caps its responses
  // here). Values above kMaxGlbBytes are treated as kMaxGlbBytes.
  int64_t max_bytes = kMaxGlbBytes;
};

// The .glb bytes of `rest.faces` animated through `frames` (layout above).
//
// `rest` supplies the faces and the vertex count; its positions are used only
// when `frames` is empty (then the file is the static rest mesh, no targets).
// Every frame is a vertex array of rest.num_vertices() rows in rest's vertex
// order.
//
// Errors (INVALID_ARGUMENT; nothing is produced):
//   * rest has no vertices or no faces;
//   * a face index outside [0, rest.num_vertices()) (names face, corner,
//     index and the vertex count);
//   * frame i has a row count different from rest.num_vertices() (names the
//     frame and both counts);
//   * a non-finite coordinate in frame i (names frame, vertex and axis), or in
//     rest when it is written (frames empty);
//   * frames_per_second not finite or not > 0;
//   * the file would exceed options.max_bytes (names the size and the counts
//     to reduce).
absl::StatusOr<std::string> EncodeAnimatedGlb(const Mesh& rest, const std::vector<Vertices>& frames,
                                              const AnimatedMeshOptions& options = {});

// EncodeAnimatedGlb written to `path` (overwritten; the folder must exist).
// Errors: those of EncodeAnimatedGlb, and INTERNAL if the file cannot be
// opened or written (the message names the path). A failed write may leave a
// partial file behind.
absl::Status WriteAnimatedGlb(const std::string& path, const Mesh& rest,
                              const std::vector<Vertices>& frames,
                              const AnimatedMeshOptions& options = {});

}  // namespace rigless
