#include "core/io/skinned_export.h"

#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Exporter.hpp>
#include <assimp/Importer.hpp>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "core/base/read_file.h"
#include "core/base/status_macros.h"
#include "core/base/version.h"
#include "core/io/character_importer.h"
#include "core/skinning/lbs_fit.h"

namespace rigless {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

std::string Lower(std::string s) { return absl::AsciiStrToLower(s); }

// Translation by −c times `to_rest`: the inverse bind matrix of a joint at c for a mesh
// whose rest world positions are to_rest · p.
Eigen::Affine3f InverseBind(const Eigen::Vector3f& c, const Eigen::Affine3f& to_rest) {
  return Eigen::Translation3f(-c) * to_rest;
}

}  // namespace

// ---------------------------------------------------------------------------------------
// The part skin

absl::StatusOr<PartSkin> BuildPartSkin(const Mesh& rest, const Character* character,
                                       const SparseWeights& weights, const PartCentres& centres,
                                       const std::vector<PartTransforms>& frames,
                                       const std::vector<std::string>& part_names,
                                       const std::vector<std::string>& taken_names,
                                       double frames_per_second, int influences) {
  const int num_parts = weights.num_parts;
  if (weights.num_vertices() != rest.num_vertices()) {
    return absl::InvalidArgumentError(absl::StrCat("part skin: ", weights.num_vertices(),
                                                   " weight rows for ", rest.num_vertices(),
                                                   " rest vertices"));
  }
  if (centres.rows() != num_parts) {
    return absl::InvalidArgumentError(
        absl::StrCat("part skin: ", centres.rows(), " centres for ", num_parts, " parts"));
  }
  if (frames.empty()) return absl::InvalidArgumentError("part skin: no frames");
  if (!(frames_per_second > 0) || !std::isfinite(frames_per_second)) {
    return absl::InvalidArgumentError(
        absl::StrCat("part skin: frames per second must be > 0, got ", frames_per_second));
  }
  if (!part_names.empty() && static_cast<int>(part_names.size()) != num_parts) {
    return absl::InvalidArgumentError(
        absl::StrCat("part skin: ", part_names.size(), " part names for ", num_parts, " parts"));
  }
  for (size_t f = 0; f < frames.size(); ++f) {
    if (frames[f].num_parts() != num_parts) {
      return absl::InvalidArgumentError(absl::StrCat(
          "part skin: frame ", f, " has ", frames[f].num_parts(), " parts, not ", num_parts));
    }
  }
  RIGLESS_ASSIGN_OR_RETURN(const SparseWeights kept, KeepTopInfluences(weights, influences));

  // Bones -> parts: overlap of the bone's skinning weights with the part weights.
  std::vector<int> part_of_bone;
  std::vector<double> part_mass(num_parts, 0.0);
  for (int i = 0; i < kept.num_vertices(); ++i) {
    for (int j = 0; j < kept.influences(); ++j) part_mass[kept.parts(i, j)] += kept.weights(i, j);
  }
  const int most_used =
      static_cast<int>(std::max_element(part_mass.begin(), part_mass.end()) - part_mass.begin());
  if (character != nullptr) {
    const int num_bones = character->skeleton.num_joints();
    if (character->weights.rows() != rest.num_vertices()) {
      return absl::InvalidArgumentError(
          absl::StrCat("part skin: the character has ", character->weights.rows(),
                       " weighted vertices, the rest mesh ", rest.num_vertices()));
    }
    Eigen::MatrixXd overlap = Eigen::MatrixXd::Zero(num_bones, num_parts);
    for (int i = 0; i < kept.num_vertices(); ++i) {
      for (int b = 0; b < num_bones; ++b) {
        const float wb = character->weights(i, b);
        if (wb == 0) continue;
        for (int j = 0; j < kept.influences(); ++j) {
          overlap(b, kept.parts(i, j)) += wb * kept.weights(i, j);
        }
      }
    }
    part_of_bone.assign(num_bones, -1);
    for (int b = 0; b < num_bones; ++b) {
      Eigen::Index best = 0;
      if (overlap.row(b).maxCoeff(&best) > 0) part_of_bone[b] = static_cast<int>(best);
    }
    for (int b = 0; b < num_bones; ++b) {  // parents precede children
      if (part_of_bone[b] >= 0) continue;
      const int parent = character->skeleton.parents[b];
      part_of_bone[b] = parent >= 0 ? part_of_bone[parent] : -1;
    }
    for (int& p : part_of_bone) {
      if (p < 0) p = most_used;
    }
  }

  std::vector<char> used(num_parts, 0);
  for (int i = 0; i < kept.num_vertices(); ++i) {
    for (int j = 0; j < kept.influences(); ++j) {
      if (kept.weights(i, j) > 0) used[kept.parts(i, j)] = 1;
    }
  }
  for (int p : part_of_bone) used[p] = 1;

  PartSkin skin;
  skin.influences = influences;
  skin.frames_per_second = frames_per_second;
  std::vector<int> joint_of_part(num_parts, -1);
  const std::set<std::string> taken(taken_names.begin(), taken_names.end());
  for (int k = 0; k < num_parts; ++k) {
    if (!used[k]) continue;
    joint_of_part[k] = skin.num_joints();
    std::string name =
        part_names.empty() || part_names[k].empty() ? absl::StrCat("part_", k) : part_names[k];
    if (taken.count(name) > 0) name += "_part";
    skin.joint_names.push_back(name);
    skin.joint_part.push_back(k);
    skin.joint_rest.push_back(centres.row(k).transpose());
  }
  const int n = kept.num_vertices();
  skin.vertex_joints.setZero(n, influences);
  skin.vertex_weights.setZero(n, influences);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < influences; ++j) {
      if (kept.weights(i, j) <= 0) continue;
      skin.vertex_joints(i, j) = joint_of_part[kept.parts(i, j)];
      skin.vertex_weights(i, j) = kept.weights(i, j);
    }
  }
  for (int p : part_of_bone) skin.joint_of_bone.push_back(joint_of_part[p]);

  skin.rotations.resize(frames.size());
  skin.translations.resize(frames.size());
  for (size_t f = 0; f < frames.size(); ++f) {
    for (int j = 0; j < skin.num_joints(); ++j) {
      const int k = skin.joint_part[j];
      Eigen::Quaternionf q(frames[f].rotations[k]);
      q.normalize();
      if (f > 0 && q.dot(skin.rotations[f - 1][j]) < 0) q.coeffs() = -q.coeffs();
      skin.rotations[f].push_back(q);
      skin.translations[f].push_back(skin.joint_rest[j] + frames[f].translations[k]);
    }
  }
  return skin;
}

Vertices PlayPartSkin(const Mesh& rest, const PartSkin& skin, int frame) {
  std::vector<Eigen::Affine3f> maps(skin.num_joints());
  for (int j = 0; j < skin.num_joints(); ++j) {
    maps[j] = Eigen::Translation3f(skin.translations[frame][j]) * skin.rotations[frame][j] *
              Eigen::Translation3f(-skin.joint_rest[j]);
  }
  Vertices out(rest.num_vertices(), 3);
  for (int i = 0; i < rest.num_vertices(); ++i) {
    const Eigen::Vector3f v = rest.vertices.row(i).transpose();
    Eigen::Vector3f sum = Eigen::Vector3f::Zero();
    for (int j = 0; j < skin.influences; ++j) {
      const float w = skin.vertex_weights(i, j);
      if (w != 0) sum += w * (maps[skin.vertex_joints(i, j)] * v);
    }
    out.row(i) = sum.transpose();
  }
  return out;
}

std::vector<MeshSource> SourcesForPlainMesh(const Mesh& mesh, const std::string& name) {
  MeshSource source;
  source.node_name = name;
  source.mesh_name = name;
  source.scene_node = 0;
  source.mesh_index = 0;
  source.binding = MeshSource::Binding::kSkinned;
  source.rest_vertex.resize(mesh.num_vertices());
  for (int v = 0; v < mesh.num_vertices(); ++v) source.rest_vertex[v] = v;
  source.dominant_joint.assign(mesh.num_vertices(), -1);
  return {source};
}

bool IsSkinnedOutputExtension(const std::string& extension) {
  const std::string e = Lower(extension);
  return e == ".glb" || e == ".gltf" || e == ".fbx" || e == ".dae";
}

namespace {

// Influences of one vertex of a source: from the rest row, or rigid on its bone's joint.
void VertexInfluences(const PartSkin& skin, const MeshSource& source, int v, int32_t* joints,
                      float* weights, int* unmapped) {
  const int r = source.rest_vertex[v];
  for (int j = 0; j < skin.influences; ++j) {
    joints[j] = 0;
    weights[j] = 0;
  }
  if (r >= 0) {
    for (int j = 0; j < skin.influences; ++j) {
      joints[j] = skin.vertex_joints(r, j);
      weights[j] = skin.vertex_weights(r, j);
    }
    return;
  }
  const int bone = source.dominant_joint[v];
  joints[0] = bone >= 0 && bone < static_cast<int>(skin.joint_of_bone.size())
                  ? skin.joint_of_bone[bone]
                  : 0;
  weights[0] = 1;
  ++*unmapped;
}

// The joint an unskinned piece under `bone` follows.
int JointOfPiece(const PartSkin& skin, int bone) {
  return bone >= 0 && bone < static_cast<int>(skin.joint_of_bone.size()) ? skin.joint_of_bone[bone]
                                                                         : 0;
}

std::string Replaced(int skins, int animations, const PartSkin& skin) {
  return absl::StrCat("the input's ", skins, " skin(s) and ", animations,
                      " animation(s) were replaced by the rigless part skin (", skin.num_joints(),
                      " joints, ", skin.influences, " influences per vertex) and the animation '",
                      skin.animation_name, "' (", skin.num_frames(), " frames at ",
                      skin.frames_per_second, " fps)");
}

// ---------------------------------------------------------------------------------------
// glTF: the user's document, edited

struct GltfDocument {
  json j;
  std::string bin;  // buffer 0, the only buffer
};

absl::StatusOr<std::string> ReadBytes(const fs::path& path, const std::string& what) {
  RIGLESS_ASSIGN_OR_RETURN(std::string bytes, ReadFileBytes(path, what));
  return bytes;
}

uint32_t Le32(const std::string& s, size_t at) {
  uint32_t v = 0;
  std::memcpy(&v, s.data() + at, 4);
  return v;
}

void Align(std::string* s, size_t alignment) {
  while (s->size() % alignment != 0) s->push_back('\0');
}

std::string MimeTypeOf(const std::string& uri) {
  const std::string e = Lower(fs::path(uri).extension().string());
  if (e == ".jpg" || e == ".jpeg") return "image/jpeg";
  if (e == ".webp") return "image/webp";
  if (e == ".ktx2") return "image/ktx2";
  return "image/png";
}

absl::StatusOr<std::string> DecodeUri(const std::string& uri, const fs::path& folder,
                                      const std::string& file, const std::string& what) {
  if (absl::StartsWith(uri, "data:")) {
    const size_t comma = uri.find(',');
    if (comma == std::string::npos || uri.substr(0, comma).find(";base64") == std::string::npos) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": ", what, " has a data URI that is not base64"));
    }
    std::string bytes;
    if (!absl::Base64Unescape(uri.substr(comma + 1), &bytes)) {
      return absl::InvalidArgumentError(absl::StrCat(file, ": ", what, " has bad base64 data"));
    }
    return bytes;
  }
  return ReadBytes(folder / uri, absl::StrCat(what, " of ", file));
}

// Reads a .glb or .gltf into one self-contained document: every buffer merged into buffer
// 0, external images moved into it.
absl::StatusOr<GltfDocument> ReadGltf(const fs::path& path) {
  const std::string file = path.string();
  RIGLESS_ASSIGN_OR_RETURN(const std::string bytes, ReadBytes(path, "glTF target"));
  GltfDocument doc;
  std::string glb_bin;
  bool has_glb_bin = false;
  std::string text;
  if (bytes.size() >= 12 && bytes.compare(0, 4, "glTF") == 0) {
    if (Le32(bytes, 4) != 2) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": GLB version ", Le32(bytes, 4), ", only 2 is supported"));
    }
    size_t at = 12;
    while (at + 8 <= bytes.size()) {
      const uint32_t length = Le32(bytes, at), type = Le32(bytes, at + 4);
      if (at + 8 + length > bytes.size()) {
        return absl::InvalidArgumentError(
            absl::StrCat(file, ": GLB chunk at byte ", at, " runs past the end"));
      }
      if (type == 0x4E4F534A) text = bytes.substr(at + 8, length);
      if (type == 0x004E4942 && !has_glb_bin) {
        glb_bin = bytes.substr(at + 8, length);
        has_glb_bin = true;
      }
      at += 8 + ((length + 3) & ~3u);
    }
  } else {
    text = bytes;
  }
  doc.j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (doc.j.is_discarded() || !doc.j.is_object()) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": the glTF JSON does not parse"));
  }
  const fs::path folder = path.parent_path();
  std::vector<size_t> base;
  std::string merged;
  if (doc.j.contains("buffers")) {
    for (size_t b = 0; b < doc.j["buffers"].size(); ++b) {
      const json& buffer = doc.j["buffers"][b];
      std::string data;
      if (buffer.contains("uri")) {
        RIGLESS_ASSIGN_OR_RETURN(data, DecodeUri(buffer["uri"].get<std::string>(), folder, file,
                                                 absl::StrCat("buffer ", b)));
      } else if (b == 0 && has_glb_bin) {
        data = glb_bin;
      } else {
        return absl::InvalidArgumentError(
            absl::StrCat(file, ": buffer ", b, " has no uri and no GLB binary chunk"));
      }
      Align(&merged, 16);
      base.push_back(merged.size());
      merged += data;
    }
  }
  if (doc.j.contains("bufferViews")) {
    for (json& view : doc.j["bufferViews"]) {
      const size_t b = view.value("buffer", 0);
      if (b >= base.size()) {
        return absl::InvalidArgumentError(
            absl::StrCat(file, ": a buffer view refers to buffer ", b, " of ", base.size()));
      }
      view["buffer"] = 0;
      view["byteOffset"] = base[b] + view.value("byteOffset", size_t{0});
    }
  }
  if (doc.j.contains("images")) {
    for (size_t i = 0; i < doc.j["images"].size(); ++i) {
      json& image = doc.j["images"][i];
      if (!image.contains("uri")) continue;
      const std::string uri = image["uri"].get<std::string>();
      RIGLESS_ASSIGN_OR_RETURN(
          std::string data,
          DecodeUri(uri, folder, file, absl::StrCat("image ", i, " ('", uri, "')")));
      Align(&merged, 16);
      json view = {{"buffer", 0}, {"byteOffset", merged.size()}, {"byteLength", data.size()}};
      merged += data;
      if (!doc.j.contains("bufferViews")) doc.j["bufferViews"] = json::array();
      doc.j["bufferViews"].push_back(view);
      image.erase("uri");
      image["bufferView"] = doc.j["bufferViews"].size() - 1;
      if (!image.contains("mimeType")) {
        image["mimeType"] = absl::StartsWith(uri, "data:image/jpeg") ? "image/jpeg"
                            : absl::StartsWith(uri, "data:")         ? "image/png"
                                                                     : MimeTypeOf(uri);
      }
    }
  }
  doc.j["buffers"] = json::array({json{{"byteLength", merged.size()}}});
  doc.bin = std::move(merged);
  return doc;
}

// Accessors that primitives, skins and animations refer to.
template <typename F>
void ForEachAccessorRef(json& j, F&& f) {
  if (j.contains("meshes")) {
    for (json& mesh : j["meshes"]) {
      for (json& prim : mesh["primitives"]) {
        for (auto& [name, index] : prim["attributes"].items()) f(index);
        if (prim.contains("indices")) f(prim["indices"]);
        if (prim.contains("targets")) {
          for (json& target : prim["targets"]) {
            for (auto& [name, index] : target.items()) f(index);
          }
        }
      }
    }
  }
  if (j.contains("skins")) {
    for (json& skin : j["skins"]) {
      if (skin.contains("inverseBindMatrices")) f(skin["inverseBindMatrices"]);
    }
  }
  if (j.contains("animations")) {
    for (json& animation : j["animations"]) {
      for (json& sampler : animation["samplers"]) {
        f(sampler["input"]);
        f(sampler["output"]);
      }
    }
  }
  if (j.contains("nodes")) {
    for (json& node : j["nodes"]) {
      if (node.contains("extensions") && node["extensions"].contains("EXT_mesh_gpu_instancing")) {
        for (auto& [name, index] :
             node["extensions"]["EXT_mesh_gpu_instancing"]["attributes"].items()) {
          f(index);
        }
      }
    }
  }
}

// Every "bufferView" reference outside the accessors array (images, extensions).
void ForEachOtherBufferViewRef(json& j, bool top, const std::function<void(json&)>& f) {
  if (j.is_object()) {
    for (auto& [key, value] : j.items()) {
      if (top && (key == "accessors" || key == "bufferViews")) continue;
      if (key == "bufferView" && value.is_number_integer()) {
        f(value);
      } else {
        ForEachOtherBufferViewRef(value, false, f);
      }
    }
  } else if (j.is_array()) {
    for (json& value : j) ForEachOtherBufferViewRef(value, false, f);
  }
}

// Removes the accessors in `candidates` that nothing refers to any more, then the buffer
// views nothing refers to, and repacks the binary buffer.
void CollectGarbage(const std::set<int>& candidates, GltfDocument* doc) {
  json& j = doc->j;
  const int num_accessors = j.contains("accessors") ? static_cast<int>(j["accessors"].size()) : 0;
  std::vector<char> used(num_accessors, 0);
  ForEachAccessorRef(j, [&](json& index) { used[index.get<int>()] = 1; });
  std::vector<int> new_index(num_accessors, -1);
  json accessors = json::array();
  for (int a = 0; a < num_accessors; ++a) {
    if (!used[a] && candidates.count(a) > 0) continue;
    new_index[a] = static_cast<int>(accessors.size());
    accessors.push_back(j["accessors"][a]);
  }
  if (num_accessors > 0) j["accessors"] = accessors;
  ForEachAccessorRef(j, [&](json& index) { index = new_index[index.get<int>()]; });

  const int num_views = j.contains("bufferViews") ? static_cast<int>(j["bufferViews"].size()) : 0;
  std::vector<char> view_used(num_views, 0);
  auto mark = [&](json& index) { view_used[index.get<int>()] = 1; };
  if (j.contains("accessors")) {
    for (json& accessor : j["accessors"]) {
      if (accessor.contains("bufferView")) mark(accessor["bufferView"]);
      if (accessor.contains("sparse")) {
        mark(accessor["sparse"]["indices"]["bufferView"]);
        mark(accessor["sparse"]["values"]["bufferView"]);
      }
    }
  }
  ForEachOtherBufferViewRef(j, true, mark);
  std::vector<int> new_view(num_views, -1);
  json views = json::array();
  std::string bin;
  for (int v = 0; v < num_views; ++v) {
    if (!view_used[v]) continue;
    json view = j["bufferViews"][v];
    const size_t offset = view.value("byteOffset", size_t{0});
    const size_t length = view["byteLength"].get<size_t>();
    Align(&bin, 16);
    view["byteOffset"] = bin.size();
    bin.append(doc->bin, offset, length);
    new_view[v] = static_cast<int>(views.size());
    views.push_back(view);
  }
  if (num_views > 0) j["bufferViews"] = views;
  auto renumber = [&](json& index) { index = new_view[index.get<int>()]; };
  if (j.contains("accessors")) {
    for (json& accessor : j["accessors"]) {
      if (accessor.contains("bufferView")) renumber(accessor["bufferView"]);
      if (accessor.contains("sparse")) {
        renumber(accessor["sparse"]["indices"]["bufferView"]);
        renumber(accessor["sparse"]["values"]["bufferView"]);
      }
    }
  }
  ForEachOtherBufferViewRef(j, true, renumber);
  doc->bin = std::move(bin);
}

// Appends `bytes` as a new buffer view and an accessor over it; returns the accessor.
int AddAccessor(GltfDocument* doc, const std::string& bytes, int component_type, int count,
                const std::string& type, const json& min = nullptr, const json& max = nullptr,
                int target = 0) {
  json& j = doc->j;
  Align(&doc->bin, 16);
  json view = {{"buffer", 0}, {"byteOffset", doc->bin.size()}, {"byteLength", bytes.size()}};
  if (target != 0) view["target"] = target;
  doc->bin += bytes;
  if (!j.contains("bufferViews")) j["bufferViews"] = json::array();
  j["bufferViews"].push_back(view);
  json accessor = {{"bufferView", j["bufferViews"].size() - 1},
                   {"componentType", component_type},
                   {"count", count},
                   {"type", type}};
  if (!min.is_null()) accessor["min"] = min;
  if (!max.is_null()) accessor["max"] = max;
  if (!j.contains("accessors")) j["accessors"] = json::array();
  j["accessors"].push_back(accessor);
  return static_cast<int>(j["accessors"].size()) - 1;
}

template <typename T>
std::string Bytes(const std::vector<T>& values) {
  return std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
}

// TRS of an affine map (rotation times per-axis scale; a mirror goes into the scale).
void SetTrs(const Eigen::Affine3f& m, json* node) {
  Eigen::Matrix3f linear = m.linear();
  Eigen::Vector3f scale = linear.colwise().norm();
  if (linear.determinant() < 0) scale.x() = -scale.x();
  Eigen::Matrix3f rotation = linear * scale.cwiseInverse().asDiagonal();
  Eigen::JacobiSVD<Eigen::Matrix3f> svd(rotation, Eigen::ComputeFullU | Eigen::ComputeFullV);
  rotation = svd.matrixU() * svd.matrixV().transpose();
  const Eigen::Quaternionf q(rotation);
  node->erase("matrix");
  (*node)["translation"] = {m.translation().x(), m.translation().y(), m.translation().z()};
  (*node)["rotation"] = {q.x(), q.y(), q.z(), q.w()};
  (*node)["scale"] = {scale.x(), scale.y(), scale.z()};
}

absl::Status WriteGltfDocument(const GltfDocument& doc, const fs::path& output) {
  const std::string file = output.string();
  const bool binary = Lower(output.extension().string()) == ".glb";
  json j = doc.j;
  std::string bin_name;
  if (!binary) {
    bin_name = output.stem().string() + ".bin";
    j["buffers"][0]["uri"] = bin_name;
  }
  j["buffers"][0]["byteLength"] = doc.bin.size();
  std::string text = j.dump(binary ? -1 : 1, ' ', false, json::error_handler_t::replace);
  std::ofstream out(output, std::ios::binary);
  if (!out) return absl::InternalError(absl::StrCat("cannot open ", file, " for writing"));
  if (binary) {
    while (text.size() % 4 != 0) text.push_back(' ');
    std::string bin = doc.bin;
    Align(&bin, 4);
    const uint64_t total = 12 + 8 + text.size() + 8 + bin.size();
    if (total > (uint64_t{1} << 31)) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": the .glb would be ", total, " bytes, over 2^31"));
    }
    auto put32 = [&](uint32_t v) { out.write(reinterpret_cast<const char*>(&v), 4); };
    put32(0x46546C67);
    put32(2);
    put32(static_cast<uint32_t>(total));
    put32(static_cast<uint32_t>(text.size()));
    put32(0x4E4F534A);
    out << text;
    put32(static_cast<uint32_t>(bin.size()));
    put32(0x004E4942);
    out << bin;
  } else {
    out << text;
    std::ofstream bin_out(output.parent_path() / bin_name, std::ios::binary);
    bin_out << doc.bin;
    if (!bin_out) {
      return absl::InternalError(
          absl::StrCat("writing ", (output.parent_path() / bin_name).string(), " failed"));
    }
  }
  if (!out) return absl::InternalError(absl::StrCat("writing ", file, " failed"));
  return absl::OkStatus();
}

absl::Status WriteEditedGltf(const fs::path& target_file, const std::vector<MeshSource>& sources,
                             const PartSkin& skin, const fs::path& output,
                             SkinnedWriteReport* report) {
  const std::string file = target_file.string();
  RIGLESS_ASSIGN_OR_RETURN(GltfDocument doc, ReadGltf(target_file));
  json& j = doc.j;
  if (!j.contains("nodes") || !j.contains("meshes")) {
    return absl::InvalidArgumentError(absl::StrCat(file, " has no nodes or meshes"));
  }
  const int num_nodes = static_cast<int>(j["nodes"].size());
  const int scene = j.value("scene", 0);
  if (!j.contains("scenes") || scene >= static_cast<int>(j["scenes"].size())) {
    return absl::InvalidArgumentError(absl::StrCat(file, " has no scene ", scene));
  }
  std::vector<int> parent(num_nodes, -1);
  for (int n = 0; n < num_nodes; ++n) {
    if (!j["nodes"][n].contains("children")) continue;
    for (const json& c : j["nodes"][n]["children"]) parent[c.get<int>()] = n;
  }
  // Pre-order from the scene's roots: the order assimp imports nodes in.
  std::vector<int> order;
  std::function<void(int)> visit = [&](int n) {
    order.push_back(n);
    if (j["nodes"][n].contains("children")) {
      for (const json& c : j["nodes"][n]["children"]) visit(c.get<int>());
    }
  };
  for (const json& root : j["scenes"][scene]["nodes"]) visit(root.get<int>());
  // Mesh instances in the order assimp imports them: the scene's nodes in pre-order, a
  // node's primitives in order (assimp's own mesh numbering differs from glTF's, so the
  // sources are matched by node order, and checked by name and vertex counts).
  std::vector<std::vector<const MeshSource*>> by_node;
  for (const MeshSource& s : sources) {
    if (by_node.empty() || by_node.back().front()->scene_node != s.scene_node)
      by_node.emplace_back();
    by_node.back().push_back(&s);
  }
  struct Instance {
    int node;
    int mesh;
    std::vector<const MeshSource*> primitives;
  };
  std::vector<Instance> instances;
  size_t next = 0;
  for (int n : order) {
    const json& node = j["nodes"][n];
    if (!node.contains("mesh")) continue;
    const int m = node["mesh"].get<int>();
    const std::string name = node.value("name", std::string());
    const json& primitives = j["meshes"][m]["primitives"];
    if (next >= by_node.size() || by_node[next].size() != primitives.size()) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": node ", n, " ('", name, "') has ", primitives.size(),
                       " primitive(s) of mesh ", m, "; the loaded character has ",
                       next < by_node.size() ? absl::StrCat(by_node[next].size(), " for node '",
                                                            by_node[next].front()->node_name, "'")
                                             : std::string("no more mesh instances")));
    }
    Instance instance{n, m, by_node[next++]};
    if (!name.empty() && name != instance.primitives.front()->node_name) {
      report->notes.push_back(absl::StrCat("glTF node ", n, " '", name, "' matched to '",
                                           instance.primitives.front()->node_name, "' by order"));
    }
    for (size_t p = 0; p < primitives.size(); ++p) {
      const int count = j["accessors"][primitives[p]["attributes"]["POSITION"].get<int>()]["count"];
      if (count != instance.primitives[p]->num_vertices()) {
        return absl::InvalidArgumentError(
            absl::StrCat(file, ": mesh ", m, " ('", j["meshes"][m].value("name", ""),
                         "') primitive ", p, " of node '", name, "' has ", count,
                         " vertices; the loader read ", instance.primitives[p]->num_vertices()));
      }
    }
    instances.push_back(std::move(instance));
  }
  if (next != by_node.size()) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": the loader read ", by_node.size(),
                                                   " nodes with meshes, the glTF scene has ",
                                                   next));
  }

  // Remove the input's skins, animations and old joint weights.
  std::set<int> candidates;
  const int old_skins = j.contains("skins") ? static_cast<int>(j["skins"].size()) : 0;
  const int old_animations =
      j.contains("animations") ? static_cast<int>(j["animations"].size()) : 0;
  ForEachAccessorRef(j, [&](json&) {});
  if (j.contains("skins")) {
    for (json& s : j["skins"]) {
      if (s.contains("inverseBindMatrices")) candidates.insert(s["inverseBindMatrices"].get<int>());
    }
  }
  if (j.contains("animations")) {
    for (json& a : j["animations"]) {
      for (json& sampler : a["samplers"]) {
        candidates.insert(sampler["input"].get<int>());
        candidates.insert(sampler["output"].get<int>());
      }
    }
  }
  j.erase("skins");
  j.erase("animations");
  for (json& node : j["nodes"]) node.erase("skin");

  // Skinned mesh primitives: new JOINTS_n / WEIGHTS_n.
  std::set<int> skinned_meshes;
  for (const Instance& instance : instances) {
    if (instance.primitives.front()->binding != MeshSource::Binding::kSkinned) continue;
    if (!skinned_meshes.insert(instance.mesh).second) {
      report->notes.push_back(absl::StrCat("mesh ", instance.mesh,
                                           " is used by several skinned nodes: all get the "
                                           "weights of its first instance"));
    }
  }
  for (int m : skinned_meshes) {
    for (json& prim : j["meshes"][m]["primitives"]) {
      std::vector<std::string> old;
      for (auto& [name, index] : prim["attributes"].items()) {
        if (absl::StartsWith(name, "JOINTS_") || absl::StartsWith(name, "WEIGHTS_")) {
          old.push_back(name);
          candidates.insert(index.get<int>());
        }
      }
      for (const std::string& name : old) prim["attributes"].erase(name);
    }
  }
  CollectGarbage(candidates, &doc);

  // Joint nodes under one root.
  const int parts_root = static_cast<int>(j["nodes"].size());
  j["nodes"].push_back({{"name", "rigless_parts"}, {"children", json::array()}});
  std::vector<int> joint_node(skin.num_joints());
  for (int k = 0; k < skin.num_joints(); ++k) {
    joint_node[k] = static_cast<int>(j["nodes"].size());
    j["nodes"][parts_root]["children"].push_back(joint_node[k]);
    const Eigen::Vector3f& c = skin.joint_rest[k];
    j["nodes"].push_back({{"name", skin.joint_names[k]}, {"translation", {c.x(), c.y(), c.z()}}});
  }
  j["scenes"][scene]["nodes"].push_back(parts_root);

  const bool wide = skin.num_joints() > 255;
  std::set<int> written_meshes;
  std::vector<std::pair<Eigen::Affine3f, int>> skins_by_placement;
  j["skins"] = json::array();
  std::set<int> reparented;
  for (const Instance& instance : instances) {
    const MeshSource& first = *instance.primitives.front();
    json& node = j["nodes"][instance.node];
    if (first.binding == MeshSource::Binding::kSkinned) {
      ++report->skinned_primitives;
      if (written_meshes.insert(instance.mesh).second) {
        for (size_t p = 0; p < instance.primitives.size(); ++p) {
          const MeshSource& s = *instance.primitives[p];
          const int count = s.num_vertices();
          std::vector<int32_t> joints(skin.influences);
          std::vector<float> weights(skin.influences);
          for (int set = 0; set * 4 < skin.influences; ++set) {
            std::vector<uint8_t> j8;
            std::vector<uint16_t> j16;
            std::vector<float> w;
            for (int v = 0; v < count; ++v) {
              int unmapped = 0;
              VertexInfluences(skin, s, v, joints.data(), weights.data(), &unmapped);
              if (set == 0) report->unmapped_vertices += unmapped;
              for (int c = 0; c < 4; ++c) {
                const int slot = 4 * set + c;
                const bool on = slot < skin.influences && weights[slot] > 0;
                j8.push_back(static_cast<uint8_t>(on ? joints[slot] : 0));
                j16.push_back(static_cast<uint16_t>(on ? joints[slot] : 0));
                w.push_back(on ? weights[slot] : 0.0f);
              }
            }
            json& prim = j["meshes"][instance.mesh]["primitives"][p];
            prim["attributes"][absl::StrCat("JOINTS_", set)] =
                wide ? AddAccessor(&doc, Bytes(j16), 5123, count, "VEC4", nullptr, nullptr, 34962)
                     : AddAccessor(&doc, Bytes(j8), 5121, count, "VEC4", nullptr, nullptr, 34962);
            prim["attributes"][absl::StrCat("WEIGHTS_", set)] =
                AddAccessor(&doc, Bytes(w), 5126, count, "VEC4", nullptr, nullptr, 34962);
          }
        }
      }
      // One skin per placement of the mesh space.
      int skin_index = -1;
      for (const auto& [placement, index] : skins_by_placement) {
        if (placement.matrix() == first.to_rest.matrix()) skin_index = index;
      }
      if (skin_index < 0) {
        std::vector<float> ibm;
        for (int k = 0; k < skin.num_joints(); ++k) {
          const Eigen::Matrix4f m = InverseBind(skin.joint_rest[k], first.to_rest).matrix();
          ibm.insert(ibm.end(), m.data(), m.data() + 16);  // column-major, as glTF
        }
        skin_index = static_cast<int>(j["skins"].size());
        json joints = json::array();
        for (int n : joint_node) joints.push_back(n);
        j["skins"].push_back({{"name", "rigless_parts"},
                              {"skeleton", parts_root},
                              {"joints", joints},
                              {"inverseBindMatrices",
                               AddAccessor(&doc, Bytes(ibm), 5126, skin.num_joints(), "MAT4")}});
        skins_by_placement.emplace_back(first.to_rest, skin_index);
      }
      // The skinned mesh moves to a new root node; the old node stays as a transform.
      json moved = {{"name", node.value("name", std::string())},
                    {"mesh", instance.mesh},
                    {"skin", skin_index}};
      if (node.contains("weights")) moved["weights"] = node["weights"];
      node.erase("mesh");
      node.erase("weights");
      j["nodes"].push_back(moved);
      j["scenes"][scene]["nodes"].push_back(j["nodes"].size() - 1);
    } else if (first.binding == MeshSource::Binding::kStatic) {
      ++report->static_primitives;
    } else {
      // An unskinned piece under a bone: under the joint of the bone's part.
      bool ancestor_moved = false;
      for (int p = parent[instance.node]; p >= 0; p = parent[p]) {
        if (reparented.count(p) > 0) ancestor_moved = true;
      }
      if (ancestor_moved) continue;
      const int joint = JointOfPiece(skin, first.joint);
      const int from = parent[instance.node];
      json& siblings = from >= 0 ? j["nodes"][from]["children"] : j["scenes"][scene]["nodes"];
      json kept_siblings = json::array();
      for (const json& c : siblings) {
        if (c.get<int>() != instance.node) kept_siblings.push_back(c);
      }
      siblings = kept_siblings;
      if (from >= 0 && siblings.empty()) j["nodes"][from].erase("children");
      if (!j["nodes"][joint_node[joint]].contains("children")) {
        j["nodes"][joint_node[joint]]["children"] = json::array();
      }
      j["nodes"][joint_node[joint]]["children"].push_back(instance.node);
      SetTrs(Eigen::Translation3f(-skin.joint_rest[joint]) * first.to_rest, &node);
      reparented.insert(instance.node);
      ++report->reparented_nodes;
      report->notes.push_back(
          absl::StrCat("'", first.node_name, "' (",
                       first.binding == MeshSource::Binding::kDropped
                           ? absl::StrCat("not seen by the network: ", first.drop_reason)
                           : std::string("unskinned under a bone"),
                       ") follows joint '", skin.joint_names[joint], "'"));
    }
  }

  // The animation: per joint, translation and rotation per frame.
  const int frames = skin.num_frames();
  std::vector<float> times(frames);
  for (int f = 0; f < frames; ++f) times[f] = static_cast<float>(f / skin.frames_per_second);
  const int input =
      AddAccessor(&doc, Bytes(times), 5126, frames, "SCALAR", {times.front()}, {times.back()});
  json samplers = json::array(), channels = json::array();
  for (int k = 0; k < skin.num_joints(); ++k) {
    std::vector<float> t, r;
    for (int f = 0; f < frames; ++f) {
      const Eigen::Vector3f& p = skin.translations[f][k];
      const Eigen::Quaternionf& q = skin.rotations[f][k];
      t.insert(t.end(), {p.x(), p.y(), p.z()});
      r.insert(r.end(), {q.x(), q.y(), q.z(), q.w()});
    }
    samplers.push_back({{"input", input},
                        {"output", AddAccessor(&doc, Bytes(t), 5126, frames, "VEC3")},
                        {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", samplers.size() - 1},
                        {"target", {{"node", joint_node[k]}, {"path", "translation"}}}});
    samplers.push_back({{"input", input},
                        {"output", AddAccessor(&doc, Bytes(r), 5126, frames, "VEC4")},
                        {"interpolation", "LINEAR"}});
    channels.push_back({{"sampler", samplers.size() - 1},
                        {"target", {{"node", joint_node[k]}, {"path", "rotation"}}}});
  }
  j["animations"] = json::array(
      {{{"name", skin.animation_name}, {"samplers", samplers}, {"channels", channels}}});

  const std::string replaced = Replaced(old_skins, old_animations, skin);
  j["asset"]["extras"]["rigless"] = {{"version", std::string(kVersion)},
                                     {"replaced", replaced},
                                     {"note", skin.note},
                                     {"notes", report->notes}};
  report->notes.insert(report->notes.begin(), replaced);
  report->writer = "glTF document edit";
  return WriteGltfDocument(doc, output);
}

// ---------------------------------------------------------------------------------------
// assimp: the target's scene, edited, through assimp's exporters

aiMatrix4x4 ToAssimp(const Eigen::Affine3f& a) {
  const Eigen::Matrix4f& m = a.matrix();
  return aiMatrix4x4(m(0, 0), m(0, 1), m(0, 2), m(0, 3), m(1, 0), m(1, 1), m(1, 2), m(1, 3),
                     m(2, 0), m(2, 1), m(2, 2), m(2, 3), m(3, 0), m(3, 1), m(3, 2), m(3, 3));
}

void Preorder(aiNode* node, std::vector<aiNode*>* out) {
  out->push_back(node);
  for (unsigned c = 0; c < node->mNumChildren; ++c) Preorder(node->mChildren[c], out);
}

void AddChild(aiNode* parent, aiNode* child) {
  aiNode** children = new aiNode*[parent->mNumChildren + 1];
  for (unsigned c = 0; c < parent->mNumChildren; ++c) children[c] = parent->mChildren[c];
  children[parent->mNumChildren] = child;
  delete[] parent->mChildren;
  parent->mChildren = children;
  ++parent->mNumChildren;
  child->mParent = parent;
}

void RemoveChild(aiNode* parent, aiNode* child) {
  unsigned kept = 0;
  for (unsigned c = 0; c < parent->mNumChildren; ++c) {
    if (parent->mChildren[c] != child) parent->mChildren[kept++] = parent->mChildren[c];
  }
  parent->mNumChildren = kept;
  child->mParent = nullptr;
}

// A scene of one mesh (the plain mesh target), one default material.
aiScene* SceneOfMesh(const Mesh& mesh, const std::string& name) {
  aiScene* scene = new aiScene();
  scene->mRootNode = new aiNode("root");
  aiNode* node = new aiNode(name);
  node->mNumMeshes = 1;
  node->mMeshes = new unsigned[1]{0};
  AddChild(scene->mRootNode, node);
  scene->mNumMaterials = 1;
  scene->mMaterials = new aiMaterial* [1] { new aiMaterial() };
  aiMesh* m = new aiMesh();
  m->mName = name;
  m->mMaterialIndex = 0;
  m->mPrimitiveTypes = aiPrimitiveType_TRIANGLE;
  m->mNumVertices = mesh.num_vertices();
  m->mVertices = new aiVector3D[m->mNumVertices];
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    m->mVertices[v] = aiVector3D(mesh.vertices(v, 0), mesh.vertices(v, 1), mesh.vertices(v, 2));
  }
  m->mNumFaces = mesh.num_faces();
  m->mFaces = new aiFace[m->mNumFaces];
  for (int f = 0; f < mesh.num_faces(); ++f) {
    m->mFaces[f].mNumIndices = 3;
    m->mFaces[f].mIndices = new unsigned[3]{static_cast<unsigned>(mesh.faces(f, 0)),
                                            static_cast<unsigned>(mesh.faces(f, 1)),
                                            static_cast<unsigned>(mesh.faces(f, 2))};
  }
  scene->mNumMeshes = 1;
  scene->mMeshes = new aiMesh* [1] { m };
  return scene;
}

// assimp 5.2's binary FBX writer (FBX 7.5, 64-bit record headers) leaves out the null
// record that must close every nested list, so neither assimp nor Blender can read its
// files back ("block offset is out of range", "failed to read nested block sentinel").
// Re-serialises the record tree with those sentinels; properties are copied unchanged.
absl::StatusOr<std::string> AddFbxNestedListSentinels(const std::string& in,
                                                      const std::string& file) {
  constexpr size_t kHeader = 27, kRecord = 25;
  if (in.size() < kHeader + kRecord || in.compare(0, 20, "Kaydara FBX Binary  ") != 0) {
    return absl::InternalError(absl::StrCat(file, ": not a binary FBX file"));
  }
  uint32_t version = 0;
  std::memcpy(&version, in.data() + 23, 4);
  if (version < 7500) return in;  // 32-bit headers: not the writer this works around
  auto u64 = [&](size_t at) {
    uint64_t v = 0;
    std::memcpy(&v, in.data() + at, 8);
    return v;
  };
  std::string out = in.substr(0, kHeader);
  // Copies the records in [at, end) (stopping at a null record), with sentinels.
  std::function<absl::StatusOr<size_t>(size_t, size_t)> copy =
      [&](size_t at, size_t end) -> absl::StatusOr<size_t> {
    while (at + kRecord <= end) {
      const uint64_t record_end = u64(at);
      if (record_end == 0) return at + kRecord;  // an existing null record
      const uint64_t props_length = u64(at + 16);
      const size_t name_length = static_cast<uint8_t>(in[at + 24]);
      const size_t props_end = at + kRecord + name_length + props_length;
      if (record_end > end || props_end > record_end) {
        return absl::InternalError(
            absl::StrCat(file, ": FBX record at byte ", at, " ends past its parent"));
      }
      const size_t start = out.size();
      out.append(in, at, props_end - at);
      if (props_end < record_end) {
        RIGLESS_ASSIGN_OR_RETURN(const size_t children_end, copy(props_end, record_end));
        (void)children_end;
        out.append(kRecord, '\0');
      }
      const uint64_t new_end = out.size();
      std::memcpy(&out[start], &new_end, 8);
      at = record_end;
    }
    return at;
  };
  RIGLESS_ASSIGN_OR_RETURN(const size_t top_end, copy(kHeader, in.size()));
  out.append(in, top_end - kRecord, std::string::npos);  // the top null record and footer
  return out;
}

absl::Status WriteWithAssimp(const fs::path& target_file, const std::vector<MeshSource>& sources,
                             const Mesh* plain_mesh, const PartSkin& skin, const fs::path& output,
                             SkinnedWriteReport* report) {
  const std::string file = target_file.string();
  const std::string ext = Lower(output.extension().string());
  const std::string format = ext == ".fbx"   ? "fbx"
                             : ext == ".dae" ? "collada"
                             : ext == ".glb" ? "glb2"
                                             : "gltf2";
  Assimp::Importer importer;
  std::unique_ptr<aiScene> scene;
  if (plain_mesh != nullptr) {
    scene.reset(SceneOfMesh(*plain_mesh, target_file.stem().string()));
  } else {
    internal::ConfigureCharacterImporter(importer);
    if (importer.ReadFile(file, internal::CharacterImportFlags()) == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat("assimp cannot read ", file, ": ", importer.GetErrorString()));
    }
    scene.reset(importer.GetOrphanedScene());
  }
  std::vector<aiNode*> nodes;
  Preorder(scene->mRootNode, &nodes);
  aiNode* root = scene->mRootNode;

  // Joints under one node that cancels the root's transform: joints are in world space.
  aiNode* parts = new aiNode("rigless_parts");
  parts->mTransformation = root->mTransformation;
  parts->mTransformation.Inverse();
  std::vector<aiNode*> joint_nodes;
  for (int k = 0; k < skin.num_joints(); ++k) {
    aiNode* joint = new aiNode(skin.joint_names[k]);
    joint->mTransformation = ToAssimp(Eigen::Affine3f(Eigen::Translation3f(skin.joint_rest[k])));
    AddChild(parts, joint);
    joint_nodes.push_back(joint);
  }
  AddChild(root, parts);

  std::set<unsigned> done_meshes;
  std::set<aiNode*> reparented;
  for (const MeshSource& s : sources) {
    if (s.scene_node < 0 || s.scene_node >= static_cast<int>(nodes.size()) || s.mesh_index < 0 ||
        s.mesh_index >= static_cast<int>(scene->mNumMeshes)) {
      return absl::InvalidArgumentError(absl::StrCat(file, ": mesh '", s.mesh_name, "' of node '",
                                                     s.node_name, "' is not in assimp's scene"));
    }
    aiNode* node = nodes[s.scene_node];
    aiMesh* mesh = scene->mMeshes[s.mesh_index];
    if (static_cast<int>(mesh->mNumVertices) != s.num_vertices()) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": mesh '", s.mesh_name, "' has ", mesh->mNumVertices,
                       " vertices, the loader read ", s.num_vertices()));
    }
    if (s.binding == MeshSource::Binding::kSkinned) {
      ++report->skinned_primitives;
      if (!done_meshes.insert(s.mesh_index).second) continue;
      for (unsigned b = 0; b < mesh->mNumBones; ++b) delete mesh->mBones[b];
      delete[] mesh->mBones;
      mesh->mBones = nullptr;
      mesh->mNumBones = 0;
      std::vector<std::vector<aiVertexWeight>> per_joint(skin.num_joints());
      std::vector<int32_t> joints(skin.influences);
      std::vector<float> weights(skin.influences);
      for (int v = 0; v < s.num_vertices(); ++v) {
        VertexInfluences(skin, s, v, joints.data(), weights.data(), &report->unmapped_vertices);
        for (int c = 0; c < skin.influences; ++c) {
          if (weights[c] > 0) per_joint[joints[c]].emplace_back(v, weights[c]);
        }
      }
      std::vector<aiBone*> bones;
      for (int k = 0; k < skin.num_joints(); ++k) {
        if (per_joint[k].empty()) continue;
        aiBone* bone = new aiBone();
        bone->mName = skin.joint_names[k];
        bone->mOffsetMatrix = ToAssimp(InverseBind(skin.joint_rest[k], s.to_rest));
        bone->mNumWeights = static_cast<unsigned>(per_joint[k].size());
        bone->mWeights = new aiVertexWeight[bone->mNumWeights];
        std::copy(per_joint[k].begin(), per_joint[k].end(), bone->mWeights);
        bones.push_back(bone);
      }
      mesh->mNumBones = static_cast<unsigned>(bones.size());
      mesh->mBones = new aiBone*[bones.size()];
      std::copy(bones.begin(), bones.end(), mesh->mBones);
    } else if (s.binding == MeshSource::Binding::kStatic) {
      ++report->static_primitives;
    } else {
      bool ancestor_moved = false;
      for (aiNode* p = node; p != nullptr; p = p->mParent) {
        if (reparented.count(p) > 0) ancestor_moved = true;
      }
      if (ancestor_moved) continue;
      const int joint = JointOfPiece(skin, s.joint);
      if (node->mParent != nullptr) RemoveChild(node->mParent, node);
      node->mTransformation = ToAssimp(Eigen::Translation3f(-skin.joint_rest[joint]) * s.to_rest);
      AddChild(joint_nodes[joint], node);
      reparented.insert(node);
      ++report->reparented_nodes;
      report->notes.push_back(
          absl::StrCat("'", s.node_name, "' (",
                       s.binding == MeshSource::Binding::kDropped
                           ? absl::StrCat("not seen by the network: ", s.drop_reason)
                           : std::string("unskinned under a bone"),
                       ") follows joint '", skin.joint_names[joint], "'"));
    }
  }

  const int old_animations = static_cast<int>(scene->mNumAnimations);
  for (unsigned a = 0; a < scene->mNumAnimations; ++a) delete scene->mAnimations[a];
  delete[] scene->mAnimations;
  aiAnimation* animation = new aiAnimation();
  animation->mName = skin.animation_name;
  // Keys in seconds (one tick per second): the COLLADA exporter writes key times as they
  // are, the others divide by mTicksPerSecond, so this is the one choice all agree on.
  animation->mTicksPerSecond = 1;
  animation->mDuration = std::max(0, skin.num_frames() - 1) / skin.frames_per_second;
  animation->mNumChannels = skin.num_joints();
  animation->mChannels = new aiNodeAnim*[skin.num_joints()];
  for (int k = 0; k < skin.num_joints(); ++k) {
    aiNodeAnim* channel = new aiNodeAnim();
    channel->mNodeName = skin.joint_names[k];
    const unsigned frames = skin.num_frames();
    channel->mNumPositionKeys = channel->mNumRotationKeys = channel->mNumScalingKeys = frames;
    channel->mPositionKeys = new aiVectorKey[frames];
    channel->mRotationKeys = new aiQuatKey[frames];
    channel->mScalingKeys = new aiVectorKey[frames];
    for (unsigned f = 0; f < frames; ++f) {
      const Eigen::Vector3f& t = skin.translations[f][k];
      const Eigen::Quaternionf& q = skin.rotations[f][k];
      const double time = f / skin.frames_per_second;
      channel->mPositionKeys[f] = aiVectorKey(time, aiVector3D(t.x(), t.y(), t.z()));
      channel->mRotationKeys[f] = aiQuatKey(time, aiQuaternion(q.w(), q.x(), q.y(), q.z()));
      channel->mScalingKeys[f] = aiVectorKey(time, aiVector3D(1, 1, 1));
    }
    animation->mChannels[k] = channel;
  }
  scene->mNumAnimations = 1;
  scene->mAnimations = new aiAnimation* [1] { animation };
  const std::string replaced = Replaced(plain_mesh != nullptr ? 0 : 1, old_animations, skin);
  report->notes.insert(report->notes.begin(), replaced);
  report->writer = absl::StrCat("assimp ", format, " exporter");

  Assimp::Exporter exporter;
  if (exporter.Export(scene.get(), format, output.string()) != AI_SUCCESS) {
    return absl::InternalError(absl::StrCat("assimp's ", format, " exporter could not write ",
                                            output.string(), ": ", exporter.GetErrorString()));
  }
  if (format == "fbx") {
    RIGLESS_ASSIGN_OR_RETURN(const std::string written, ReadBytes(output, "written FBX"));
    RIGLESS_ASSIGN_OR_RETURN(const std::string fixed,
                             AddFbxNestedListSentinels(written, output.string()));
    std::ofstream out(output, std::ios::binary | std::ios::trunc);
    out << fixed;
    if (!out) return absl::InternalError(absl::StrCat("writing ", output.string(), " failed"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status WriteSkinnedAsset(const fs::path& target_file, const std::vector<MeshSource>& sources,
                               const Mesh* plain_mesh, const Character* character,
                               const PartSkin& skin, const fs::path& output,
                               SkinnedWriteReport* report) {
  (void)character;
  const std::string ext = Lower(output.extension().string());
  if (!IsSkinnedOutputExtension(ext)) {
    return absl::InvalidArgumentError(
        absl::StrCat("output ", output.string(), ": unknown extension '", ext,
                     "'; skinned output writes ", kSkinnedOutputExtensions));
  }
  SkinnedWriteReport local;
  if (report == nullptr) report = &local;
  const std::string in_ext = Lower(target_file.extension().string());
  if (plain_mesh == nullptr && (in_ext == ".glb" || in_ext == ".gltf") &&
      (ext == ".glb" || ext == ".gltf")) {
    return WriteEditedGltf(target_file, sources, skin, output, report);
  }
  return WriteWithAssimp(target_file, sources, plain_mesh, skin, output, report);
}

}  // namespace rigless
