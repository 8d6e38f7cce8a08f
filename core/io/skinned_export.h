// Writing a retarget as what engines and DCC tools play: the user's own asset with a skin of
// one joint per part and one animation (issue 14).
//
// rigless's result is linear blend skinning of K per-part rigid transforms with the
// predicted weights: v_i = Σ_k W_ik (R_k (v̄_i − C_k) + C_k + t_k). As a skin: joint k is a
// node at the part centre C_k (rest: translation C_k, no rotation), its inverse bind matrix
// is translate(−C_k) · (mesh space → rest world), and frame f sets the joint's rotation R_k
// and translation C_k + t_k, so joint_k · inverse_bind_k · p = R_k (v̄ − C_k) + C_k + t_k
// for a vertex p of the mesh whose rest position is v̄. Everything is in the target asset's
// world space and units.
//
// What is written (WriteSkinnedAsset):
//   * glTF target (.glb/.gltf) to .glb/.gltf: the user's document itself, edited: every mesh,
//     primitive, material, texture, image, sampler, UV set, normal, morph target, camera,
//     light, extension and non-joint node is kept as it was. Changed: each skinned mesh
//     instance moves to a new root node of the same name (identity transform, the old node
//     stays as an empty transform) with the part skin; its primitives' JOINTS_n/WEIGHTS_n
//     are replaced by the predicted weights (JOINTS_0/WEIGHTS_0 for 4 influences, plus
//     JOINTS_1/WEIGHTS_1 for 8; unused slots weight 0 on joint 0). Unskinned meshes that
//     hang under a bone (held props, helmets, capes, and what the loader dropped) are
//     re-parented to the joint of the part their bone falls in (PartSkin::joint_of_bone),
//     their rest placement kept. The input's skins and animations are removed (with the
//     accessors and buffer views only they used) and replaced by the part skin and one
//     animation named `PartSkin::animation_name`; asset.extras.rigless says what was
//     replaced. The joints hang under one new root node `rigless_parts`.
//   * any other target (FBX, COLLADA, .x, ...) or output (.fbx, .dae): assimp's scene of the
//     target, edited the same way and written by assimp's exporter. Carried: meshes, UVs,
//     normals, vertex colours, materials (assimp's material properties and texture paths;
//     embedded textures where the format embeds them), the node hierarchy. Not carried:
//     what assimp does not import or export (glTF extensions, FBX-specific properties,
//     cameras and lights in some formats).
//   * a plain mesh target (OBJ, PLY, OFF, STL; SourcesForPlainMesh): one mesh, one node.
//
// Thread safety: functions touch only their arguments.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "core/base/matrix.h"
#include "core/geometry/mesh.h"
#include "core/io/character.h"
#include "core/skinning/articulation.h"

namespace rigless {

// The part skin of a target: joints, per-vertex influences and the per-frame joint motion.
struct PartSkin {
  // J joints, one per used part, in increasing part order.
  std::vector<std::string> joint_names;     // unique; canonical slot names or "part_<k>"
  std::vector<int> joint_part;              // part id (0..K-1) of each joint
  std::vector<Eigen::Vector3f> joint_rest;  // rest position = part centre, world units
  // Per row of the rest mesh: `influences` (joint index, weight) pairs, largest first,
  // weights summing to 1 (unused trailing slots: joint 0, weight 0).
  int influences = 8;
  RowMatrixXi vertex_joints;
  RowMatrixXf vertex_weights;
  // Per bone (Skeleton joint) of the target: the output joint that unskinned pieces hanging
  // under it, and vertices the network did not see that it moved most, follow. Empty for
  // a plain mesh.
  std::vector<int> joint_of_bone;
  // Frames: F × J rotations (unit, each joint's sign continuous over frames) and
  // translations (the joint's world position C_k + t_k).
  double frames_per_second = 30;
  std::vector<std::vector<Eigen::Quaternionf>> rotations;
  std::vector<std::vector<Eigen::Vector3f>> translations;
  std::string animation_name = "rigless";
  // Free text for the output's metadata (what produced it).
  std::string note;

  int num_joints() const { return static_cast<int>(joint_names.size()); }
  int num_frames() const { return static_cast<int>(rotations.size()); }
};

// The part skin of `rest` (the mesh the transforms were computed on: Character::rest, or
// a plain mesh) from its top-k part weights (rows = rest rows, part ids in [0, K)), the
// centres the transforms are expressed about (K×3, world units) and one PartTransforms per
// frame. Keeps the `influences` (1..weights.influences()) largest weights per vertex,
// renormalised. Joints: the parts any kept influence uses, plus those `bones` need.
// `part_names` (K names, or empty: "part_<k>") name the joints; a name already used by a
// node in `taken_names` gets the suffix "_part". `character` (may be null for a plain mesh)
// gives the bones: each bone's part is the one its skinning weights overlap most with
// (Σ_i W_bone(i, b) · W_part(i, k)); a bone without weight takes its nearest weighted
// ancestor's, else the most used part.
// Errors: InvalidArgument on shape mismatches (naming the counts), no frames, fps not > 0.
absl::StatusOr<PartSkin> BuildPartSkin(const Mesh& rest, const Character* character,
                                       const SparseWeights& weights, const PartCentres& centres,
                                       const std::vector<PartTransforms>& frames,
                                       const std::vector<std::string>& part_names,
                                       const std::vector<std::string>& taken_names,
                                       double frames_per_second, int influences);

// What the skin plays at frame f on the rest mesh's rows (N×3): the vertex stream the
// file reproduces. Precondition: 0 <= frame < skin.num_frames(), rest rows = skin rows.
Vertices PlayPartSkin(const Mesh& rest, const PartSkin& skin, int frame);

// The single source of a plain mesh (every vertex its own rest row, identity placement).
std::vector<MeshSource> SourcesForPlainMesh(const Mesh& mesh, const std::string& name);

// Output formats by extension (lower case, with the dot). Unknown: empty.
//   ".glb" glTF binary, ".gltf" glTF JSON + .bin beside it, ".fbx" FBX binary, ".dae" COLLADA.
bool IsSkinnedOutputExtension(const std::string& extension);
constexpr char kSkinnedOutputExtensions[] = ".glb, .gltf, .fbx, .dae";

struct SkinnedWriteReport {
  int skinned_primitives = 0;      // primitives (mesh instances) given the part skin
  int reparented_nodes = 0;        // unskinned pieces moved under a part joint
  int static_primitives = 0;       // meshes under no bone, left where they are
  int unmapped_vertices = 0;       // vertices the network did not see, following their bone
  std::vector<std::string> notes;  // one line per thing the user should know
  std::string writer;              // "glTF document edit" or "assimp <format id>"
};

// Writes `target_file` (whose loaded sources are `sources`; for a plain mesh,
// SourcesForPlainMesh and `plain_mesh`) with the skin to `output` (format by extension).
// Errors: InvalidArgument for an unknown output extension (before anything is read), a
// target that does not match its sources (names the primitive and both vertex counts),
// a file assimp or the glTF reader cannot read; Internal when writing fails (names the
// path).
absl::Status WriteSkinnedAsset(const std::filesystem::path& target_file,
                               const std::vector<MeshSource>& sources, const Mesh* plain_mesh,
                               const Character* character, const PartSkin& skin,
                               const std::filesystem::path& output,
                               SkinnedWriteReport* report = nullptr);

}  // namespace rigless
