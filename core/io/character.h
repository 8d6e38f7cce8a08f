// Skinned, animated characters: loading (through assimp) and the three posing
// primitives that everything else builds on (clip sampling, forward kinematics,
// linear blend skinning).
//
// Formats: glTF 2.0 (.glb, .gltf), FBX, COLLADA (.dae), DirectX (.x), B3D, IQM,
// MD5 (.md5mesh), SMD, OGRE XML, read by assimp 5.2. Only those readers of assimp are
// enabled (its other ~40 readers are removed before a file is read), so a file of any
// other format, BVH included, is rejected without being parsed.
// docs/assets-loading.md describes what the loader does per family of files and
// how it was checked against the reference meshes of ../shared/eval/dev.
//
// Conventions used throughout:
//   * World space is the file's scene space after every static node transform
//     (for the shared assets: +Y up, facing +Z, in the asset's units).
//   * A joint's world transform maps joint-local coordinates to world space.
//   * A joint's local transform is relative to its parent joint; for a root
//     joint (parent -1) it is relative to the world, so it includes the static
//     transforms of the file's non-joint nodes above it (an "Armature" node's
//     Z-up→Y-up rotation and unit scale, for example).
//   * Skinning: v_i = Σ_j W_ij · world_j · inverse_bind_j · rest_i (LBS). With
//     world_j = rest world (the inverse of inverse_bind_j) every vertex stays at
//     its rest position.
//
// Pose pipeline, kept in three steps so that callers can change any of them
// (random local rotations, bone-length changes, root-motion removal):
//
//   std::vector<Eigen::Affine3f> local = SampleClipLocal(character, clip, t);
//   std::vector<Eigen::Affine3f> world = WorldTransforms(character.skeleton, local);
//   Vertices posed = SkinVertices(character, world);
//
// Thread safety: a loaded Character is an immutable value; all functions here
// are reentrant and may run concurrently on the same Character.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"
#include "core/geometry/validate.h"

namespace rigless {

// Joint hierarchy with its bind (rest) pose. All vectors have one entry per
// joint, J = joint_names.size().
struct Skeleton {
  // Unique node names from the file (assimp's generated name where the file
  // has none). Names are labels, the node is the identity: glTF nodes that share
  // a name (a common export of stylised humanoids) are told apart by "#2", "#3",
  // … appended to the later ones in the file's node order.
  std::vector<std::string> joint_names;
  // Parent joint index, -1 for roots. parents[j] < j: parents come before
  // children, so one forward pass computes world transforms.
  std::vector<int> parents;
  // Bind-pose local transforms: rest_world(parent)^-1 · rest_world(j); for roots
  // the rest world transform itself. Derived from the file's inverse bind
  // matrices, not from the node transforms (they differ in some files, e.g.
  // Quaternius animals).
  std::vector<Eigen::Affine3f> rest_local;
  // Inverse of each joint's rest world transform: maps rest-pose world positions
  // into the joint's frame. For joints the skins do not list (nodes between two
  // skin joints) it is computed from the parent's rest pose and the node's own
  // transform; such joints have zero skinning weight.
  std::vector<Eigen::Affine3f> inverse_bind;
  // Static world transform of the non-joint nodes above each root joint
  // (identity for non-roots). SampleClipLocal returns root_offset · T · R · S so
  // that a sampled root local is relative to the world like rest_local.
  std::vector<Eigen::Affine3f> root_offset;
  // The file's own node transform of each joint, as translation, rotation and
  // scale (the pose shown when no clip plays; not necessarily the bind pose).
  // Clip channels that the file leaves unanimated fall back to these.
  std::vector<Eigen::Vector3f> node_translation;
  std::vector<Eigen::Quaternionf> node_rotation;
  std::vector<Eigen::Vector3f> node_scale;

  int num_joints() const { return static_cast<int>(joint_names.size()); }
  // Index of the joint named `name`, -1 if absent.
  int FindJoint(std::string_view name) const;
};

// Keyframes of one joint's translation, rotation and scale. Each component has
// ascending times (seconds from the clip's time origin, which is the file's:
// the first key need not be at 0) and one value per time. A component the clip
// does not animate is empty and samples as the joint's node transform.
struct JointTrack {
  std::vector<double> translation_times;
  std::vector<Eigen::Vector3f> translations;
  std::vector<double> rotation_times;
  std::vector<Eigen::Quaternionf> rotations;  // unit quaternions
  std::vector<double> scale_times;
  std::vector<Eigen::Vector3f> scales;
};

// One animation clip, keyed per joint; interpolation is linear for translation
// and scale and spherical-linear for rotation (glTF's LINEAR; step and cubic
// spline clips are sampled as assimp converts them, i.e. as linear keys).
struct AnimationClip {
  std::string name;                // the file's name (may be empty for glTF)
  double start_s = 0;              // time of the first key, seconds (glTF clips may start after 0)
  double duration_s = 0;           // time of the last key, seconds (not end - start)
  std::vector<JointTrack> tracks;  // J entries, indexed like Skeleton
};

// What the loader kept, dropped and merged (for logs and reports).
struct CharacterLoadReport {
  int source_vertices = 0;                  // vertices of the meshes kept, before merging seams
  int dropped_prop_vertices = 0;            // removed by CharacterLoadOptions::held_prop_bones
  int merged_vertices = 0;                  // vertices removed by merging seam duplicates
  int dropped_faces = 0;                    // faces degenerate after merging, or not triangles
  int unweighted_vertices = 0;              // skinned vertices without weights (bound to joint 0)
  int ignored_channels = 0;                 // animation channels on nodes outside the skeleton
  std::vector<std::string> kept_meshes;     // "node/mesh (N vertices, how bound)"
  std::vector<std::string> dropped_meshes;  // "node/mesh (N vertices, why)"
};

// Where the vertices of Character::rest come from: one entry per mesh instance of the file
// (a mesh referenced by a node; for glTF, one primitive of a mesh under a node), kept or
// dropped, so that results on the rest mesh can be put back on the file's own vertices.
struct MeshSource {
  enum class Binding {
    kSkinned,  // a skinned mesh, put in its bind pose
    kRigid,    // unskinned, under `joint`, bound to it with weight 1
    kStatic,   // unskinned, under no joint: static, bound to joint 0
    kDropped,  // not in the rest mesh (drop_reason says why); hangs under `joint` (or -1)
  };
  std::string node_name;  // the file's node holding the mesh
  std::string mesh_name;  // the mesh's name as assimp reports it (may be empty)
  // The node's index in a pre-order walk of assimp's node tree from its root (0), children
  // in file order; the mesh's index in the scene's meshes as assimp numbers them (glTF:
  // mesh 0's primitives first, then mesh 1's, ...). Together they identify the instance.
  int scene_node = -1;
  int mesh_index = -1;
  Binding binding = Binding::kSkinned;
  int joint = -1;           // kRigid, kStatic (0), kDropped under a joint: the joint; kSkinned: -1
  std::string drop_reason;  // kDropped: why (also in CharacterLoadReport::dropped_meshes)
  // Maps the mesh's own vertex positions (as stored in the file, in its mesh space) to the
  // rest pose in world space: the skin's mesh space for skinned meshes, the joint's bind
  // pose times the node's offset from the joint for kRigid and kDropped ones, the node's
  // world transform for kStatic ones. For every kept vertex v, rest.vertices.row(
  // rest_vertex[v]) == to_rest · position_v up to float rounding, except for a skinned
  // mesh whose joints' bind poses another mesh defined differently.
  Eigen::Affine3f to_rest = Eigen::Affine3f::Identity();
  // Per vertex of the mesh (its own order): the row of Character::rest it became (several
  // vertices share a row where seams were merged), or -1 where it was dropped (a dropped
  // mesh, a component removed by CharacterLoadOptions::held_prop_bones).
  std::vector<int> rest_vertex;
  // Per vertex of the mesh: the joint with its largest weight (rigid and static meshes:
  // `joint`; dropped meshes under no joint: -1).
  std::vector<int> dominant_joint;
  int num_vertices() const { return static_cast<int>(rest_vertex.size()); }
};

// A character in its rest (bind) pose with skin weights, skeleton and clips.
struct Character {
  std::string name;  // file name without extension
  // The rest pose that the inverse bind matrices define, in world space (node
  // transforms applied; upright, +Y up for the shared assets). All of the
  // file's meshes and primitives merged into one (held props dropped, see
  // CharacterLoadOptions), vertices that differ only for UV/normal seams merged.
  Mesh rest;
  // N×J skinning weights, rows non-negative and summing to 1.
  Eigen::MatrixXf weights;
  Skeleton skeleton;
  std::vector<AnimationClip> clips;
  CharacterLoadReport report;
  // Every mesh instance of the file, kept or dropped, in node pre-order (see MeshSource).
  std::vector<MeshSource> sources;
};

struct CharacterLoadOptions {
  // Leave out meshes that are not skinned and hang rigidly under a joint whose
  // name contains (case-insensitively) one of held_prop_joint_names: weapons and
  // shields in hand slots. Worn attachments (helmets under "head", capes under
  // "chest") are kept and bound rigidly to their joint. Default true.
  bool drop_held_props = true;
  // Default {"handslot", "hand", "weapon", "prop"}.
  std::vector<std::string> held_prop_joint_names = {"handslot", "hand", "weapon", "prop"};
  // Bones whose rigidly bound parts of skinned meshes are held props: every
  // connected component whose vertices all have weight >= 0.999 on one of these
  // joints is dropped (the OGRE ninja's sword is part of its body mesh, skinned
  // to "Joint13"). Names must be joints of the file. Default empty.
  std::vector<std::string> held_prop_bones;
  // Merge vertices whose rest positions agree within seam_position_tolerance ×
  // the bounding-box diagonal (float rounding of one point transformed by two
  // skins) and whose weights agree within seam_weight_tolerance (max abs
  // difference per joint). Defaults true, 2e-7, 1e-4.
  bool merge_seam_vertices = true;
  float seam_position_tolerance = 2e-7f;
  float seam_weight_tolerance = 1e-4f;
  // Most vertices and faces of all meshes together, every instance of a mesh counted (a node
  // that instances a mesh adds its vertices again). Defaults: MeshLimits' (2M, 4M).
  MeshLimits limits;
  // Most joints. Default 4096: the largest rig in the shared assets has 61; film rigs with
  // face bones reach a few hundred.
  int max_joints = 4096;
  // Most entries of the dense vertices x joints weight matrix (Character::weights, 4 bytes
  // each). Default 2^28 (1 GiB): a 1M-vertex character with 268 joints.
  int64_t max_weight_entries = int64_t{1} << 28;
};

// Loads the character in `path`.
//
// Success: see Character. Every mesh of the file's scene is used: skinned ones
// are put in the bind pose, unskinned ones under a joint are bound rigidly to
// that joint (weight 1) in its bind pose, and unskinned ones elsewhere are bound
// to joint 0 at their static world position. The rest mesh is in the frame of
// the clips (a clip keyed at the bind pose reproduces it); for DirectX (.x) the
// transform of a skinned mesh's own frame is ignored, as D3DX skinning does. Joints = the nodes the
// skins list, plus nodes that lie between two of them. Clips keep the file's order. Errors
// (messages name the file):
//   NOT_FOUND         the file does not exist;
//   INVALID_ARGUMENT  assimp cannot read it (its message is included), the scene
//                     has no triangles, no mesh is skinned, a bone names a node
//                     that is missing or (outside glTF, whose files refer to nodes
//                     by index and so may repeat names) not unique, a bind
//                     matrix is singular or not finite, or the scene is larger than
//                     options.limits, max_joints or max_weight_entries allow.
absl::StatusOr<Character> LoadCharacter(const std::filesystem::path& path,
                                        const CharacterLoadOptions& options = {});

// LoadCharacter on a file's bytes in memory (what the fuzz targets feed, fuzz/). `extension`
// ("glb" or ".glb", case-insensitive) tells assimp the format, as the file name would (assimp
// falls back to sniffing the content); `name` becomes Character::name and starts messages.
// A file that refers to others (a .gltf with external buffers or images) cannot reach them.
// Errors: as LoadCharacter, plus INVALID_ARGUMENT for empty `bytes`; no NOT_FOUND.
absl::StatusOr<Character> LoadCharacterFromMemory(std::string_view bytes,
                                                  std::string_view extension, std::string_view name,
                                                  const CharacterLoadOptions& options = {});

// Local joint transforms (J) of clip `clip_index` at `time_s` seconds, keys
// interpolated (slerp for rotations), time clamped to the keys' range.
// Precondition: 0 <= clip_index < character.clips.size().
std::vector<Eigen::Affine3f> SampleClipLocal(const Character& character, int clip_index,
                                             double time_s);

// World transforms (J) from local ones (J, see Conventions): a forward pass,
// world_j = world_parent · local_j. Precondition: local.size() == J.
std::vector<Eigen::Affine3f> WorldTransforms(const Skeleton& skeleton,
                                             const std::vector<Eigen::Affine3f>& local);

// Linear blend skinning of the rest mesh by world joint transforms (J):
// N×3 posed vertices in world units, in the order of character.rest.
// Precondition: world.size() == J.
Vertices SkinVertices(const Character& character, const std::vector<Eigen::Affine3f>& world);

// Reference implementation of SkinVertices: the per-vertex, per-joint sum of the
// formula, kept to test the blocked matrix form against.
Vertices SkinVerticesNaive(const Character& character, const std::vector<Eigen::Affine3f>& world);

// SkinVertices(WorldTransforms(SampleClipLocal(...))): the clip frame at time_s.
Vertices PoseAtTime(const Character& character, int clip_index, double time_s);

// Index of the first clip named `name`, -1 if absent.
int FindClip(const Character& character, std::string_view name);

}  // namespace rigless
