#include "core/io/asset_info.h"

#include <assimp/material.h>
#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Importer.hpp>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/base/status_macros.h"
#include "core/io/bvh.h"
#include "core/io/character.h"
#include "core/io/character_importer.h"
#include "core/io/mesh_io.h"

namespace rigless {
namespace {

void DescribeNodes(const aiScene* scene, const aiNode* node, std::string* out) {
  for (unsigned k = 0; k < node->mNumMeshes; ++k) {
    const aiMesh* mesh = scene->mMeshes[node->mMeshes[k]];
    aiString material;
    if (mesh->mMaterialIndex < scene->mNumMaterials) {
      scene->mMaterials[mesh->mMaterialIndex]->Get(AI_MATKEY_NAME, material);
    }
    absl::StrAppendFormat(
        out, "  %s/%s: %u vertices, %u faces, %u UV set(s), %s, material '%s'%s\n",
        node->mName.C_Str(), mesh->mName.C_Str(), mesh->mNumVertices, mesh->mNumFaces,
        mesh->GetNumUVChannels(), mesh->HasNormals() ? "normals" : "no normals", material.C_Str(),
        mesh->mNumBones > 0 ? absl::StrCat(", skinned (", mesh->mNumBones, " bones)") : "");
  }
  for (unsigned c = 0; c < node->mNumChildren; ++c) DescribeNodes(scene, node->mChildren[c], out);
}

}  // namespace

absl::StatusOr<std::string> DescribeAssetFile(const std::filesystem::path& path) {
  const std::string file = path.string();
  std::error_code error;
  if (!std::filesystem::exists(path, error)) {
    return absl::NotFoundError(absl::StrCat(file, " does not exist"));
  }
  const std::string ext = absl::AsciiStrToLower(path.extension().string());
  std::string out = absl::StrCat(file, "\n");
  if (ext == ".bvh") {
    RIGLESS_ASSIGN_OR_RETURN(const BvhMotion motion, ReadBvh(path));
    absl::StrAppendFormat(&out, "motion capture (BVH): %zu joints, %d channels\n",
                          motion.joints.size(), motion.num_channels);
    absl::StrAppendFormat(&out, "skeleton: root '%s'\n", motion.joints.front().name);
    absl::StrAppendFormat(&out, "clip: %d frames at %.6g fps (%.3f s)\n", motion.num_frames(),
                          motion.fps(), (motion.num_frames() - 1) * motion.frame_time);
    return out;
  }
  if (ext == ".obj" || ext == ".ply" || ext == ".off" || ext == ".stl") {
    RIGLESS_ASSIGN_OR_RETURN(const Mesh mesh, ReadMesh(path));
    absl::StrAppendFormat(&out,
                          "plain mesh: %d vertices, %d triangles; no materials, skeleton "
                          "or clips are read from it\n",
                          mesh.num_vertices(), mesh.num_faces());
    return out;
  }
  Assimp::Importer importer;
  internal::ConfigureCharacterImporter(importer);
  const aiScene* scene = importer.ReadFile(file, internal::CharacterImportFlags());
  if (scene == nullptr || scene->mRootNode == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot read ", file, ": ", importer.GetErrorString()));
  }
  absl::StrAppendFormat(&out, "meshes: %u primitives\n", scene->mNumMeshes);
  DescribeNodes(scene, scene->mRootNode, &out);
  absl::StrAppendFormat(&out, "materials: %u", scene->mNumMaterials);
  for (unsigned m = 0; m < scene->mNumMaterials; ++m) {
    aiString name;
    scene->mMaterials[m]->Get(AI_MATKEY_NAME, name);
    const unsigned textures = scene->mMaterials[m]->GetTextureCount(aiTextureType_DIFFUSE) +
                              scene->mMaterials[m]->GetTextureCount(aiTextureType_BASE_COLOR);
    absl::StrAppendFormat(&out, "%s '%s'%s", m == 0 ? ":" : ",", name.C_Str(),
                          textures > 0 ? absl::StrCat(" (", textures, " texture(s))") : "");
  }
  absl::StrAppendFormat(&out, "\nembedded textures: %u\n", scene->mNumTextures);
  const absl::StatusOr<Character> character = LoadCharacter(path);
  if (!character.ok()) {
    absl::StrAppend(&out, "skeleton: none usable (", character.status().message(), ")\n");
    return out;
  }
  const Skeleton& skeleton = character->skeleton;
  int roots = 0;
  for (int p : skeleton.parents) roots += p < 0;
  absl::StrAppendFormat(&out, "skeleton: %d joints, %d root(s) ('%s')\n", skeleton.num_joints(),
                        roots, skeleton.joint_names.front());
  absl::StrAppendFormat(&out,
                        "as a rigless character: %d vertices after merging seams, %zu of %zu "
                        "mesh instances kept",
                        character->rest.num_vertices(), character->report.kept_meshes.size(),
                        character->sources.size());
  for (const std::string& dropped : character->report.dropped_meshes) {
    absl::StrAppend(&out, "\n  not given to the network: ", dropped);
  }
  absl::StrAppendFormat(&out, "\nclips: %zu\n", character->clips.size());
  for (const AnimationClip& clip : character->clips) {
    size_t keys = 0;
    for (const JointTrack& track : clip.tracks) {
      keys =
          std::max({keys, track.translations.size(), track.rotations.size(), track.scales.size()});
    }
    const double length = clip.duration_s - clip.start_s;
    absl::StrAppendFormat(&out, "  '%s': %zu frames, %.3f s%s\n", clip.name, keys, length,
                          keys > 1 && length > 0
                              ? absl::StrFormat(" (%.4g fps)", (keys - 1) / length)
                              : std::string());
  }
  return out;
}

}  // namespace rigless
