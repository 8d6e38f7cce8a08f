#include "core/io/character.h"

#include <assimp/BaseImporter.h>
#include <assimp/DefaultIOSystem.h>
#include <assimp/MemoryIOWrapper.h>
#include <assimp/config.h>
#include <assimp/importerdesc.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <assimp/Importer.hpp>
#include <cassert>
#include <cctype>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <nlohmann/json.hpp>
#include <numeric>
#include <optional>
#include <set>
#include <string>
#include <tuple>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/io/character_importer.h"

namespace rigless {
namespace {

// The loader composes transforms in double: chains of ten or more joints with
// scale factors of 100 (Blender's unit conversion) lose visible float precision.
using Affine3d = Eigen::Affine3d;

Affine3d ToEigen(const aiMatrix4x4& m) {
  Eigen::Matrix4d e;
  e << m.a1, m.a2, m.a3, m.a4, m.b1, m.b2, m.b3, m.b4, m.c1, m.c2, m.c3, m.c4, m.d1, m.d2, m.d3,
      m.d4;
  Affine3d a;
  a.matrix() = e;
  return a;
}

bool IsFiniteAffine(const Affine3d& a) { return a.matrix().allFinite(); }

// The scene's nodes flattened in pre-order (parents before children).
struct NodeTable {
  std::vector<const aiNode*> nodes;
  std::vector<int> parent;                       // -1 for the scene root
  std::vector<Affine3d> global;                  // static world transform from node transforms
  std::unordered_map<std::string, int> by_name;  // first node of each name
  std::unordered_map<std::string, int> name_count;

  void Add(const aiNode* node, int parent_index) {
    const int index = static_cast<int>(nodes.size());
    nodes.push_back(node);
    parent.push_back(parent_index);
    const Affine3d local = ToEigen(node->mTransformation);
    global.push_back(parent_index < 0 ? local : global[parent_index] * local);
    const std::string name = node->mName.C_Str();
    by_name.emplace(name, index);
    ++name_count[name];
    for (unsigned c = 0; c < node->mNumChildren; ++c) Add(node->mChildren[c], index);
  }
};

std::string NodeName(const aiNode* node) { return node->mName.C_Str(); }

// Piecewise-linear interpolation of keyed values (times ascending), clamped at
// both ends. `mix(a, b, alpha)` blends two neighbouring keys.
template <typename T, typename Mix>
T Interpolate(const std::vector<double>& times, const std::vector<T>& values, double t, Mix mix) {
  const auto it = std::upper_bound(times.begin(), times.end(), t);
  if (it == times.begin()) return values.front();
  if (it == times.end()) return values.back();
  const size_t i1 = static_cast<size_t>(it - times.begin());
  const size_t i0 = i1 - 1;
  const double dt = times[i1] - times[i0];
  const float alpha = dt > 0 ? static_cast<float>((t - times[i0]) / dt) : 0.0f;
  return mix(values[i0], values[i1], alpha);
}

// Held-prop test: does the name of any node from `mesh_node` up to
// `joint_node` (both included) contain one of the patterns?
bool HangsFromHeldPropJoint(const NodeTable& table, int joint_node, int mesh_node,
                            const std::vector<std::string>& patterns) {
  for (int n = mesh_node; n >= 0; n = table.parent[n]) {
    const std::string lower = absl::AsciiStrToLower(NodeName(table.nodes[n]));
    for (const std::string& pattern : patterns) {
      if (!pattern.empty() && absl::StrContains(lower, absl::AsciiStrToLower(pattern))) return true;
    }
    if (n == joint_node) break;
  }
  return false;
}

// Per-vertex data of all kept meshes before seams are merged.
struct RawMesh {
  std::vector<Eigen::Vector3f> positions;
  std::vector<std::vector<std::pair<int, float>>> weights;  // (joint, weight), sum 1
  std::vector<Eigen::Vector3i> faces;
};

// Union-find root with path halving.
int FindRoot(std::vector<int>& parent, int i) {
  while (parent[i] != i) i = parent[i] = parent[parent[i]];
  return i;
}

// Merges vertices whose positions agree within `position_tolerance` (max abs
// coordinate difference) and whose weights agree within `weight_tolerance`
// (max abs difference per joint), transitively. The merged vertex is the
// lowest-index member; survivors keep their original order. Returns the
// old→new index map and fills `representative` (new→old).
std::vector<int> MergeSeams(const RawMesh& raw, const Eigen::MatrixXf& dense_weights,
                            float position_tolerance, float weight_tolerance,
                            std::vector<int>* representative) {
  const int n = static_cast<int>(raw.positions.size());
  std::vector<int> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return raw.positions[a].x() < raw.positions[b].x(); });
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  for (int a = 0; a < n; ++a) {
    const int va = order[a];
    for (int b = a + 1; b < n; ++b) {
      const int vb = order[b];
      if (raw.positions[vb].x() - raw.positions[va].x() > position_tolerance) break;
      if ((raw.positions[va] - raw.positions[vb]).cwiseAbs().maxCoeff() > position_tolerance) {
        continue;
      }
      if ((dense_weights.row(va) - dense_weights.row(vb)).cwiseAbs().maxCoeff() >
          weight_tolerance) {
        continue;
      }
      const int ra = FindRoot(parent, va), rb = FindRoot(parent, vb);
      if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);
    }
  }
  std::vector<int> old_to_new(n, -1);
  representative->clear();
  for (int i = 0; i < n; ++i) {
    if (FindRoot(parent, i) == i) {
      old_to_new[i] = static_cast<int>(representative->size());
      representative->push_back(i);
    }
  }
  for (int i = 0; i < n; ++i) old_to_new[i] = old_to_new[FindRoot(parent, i)];
  return old_to_new;
}

// Removes the connected components (by shared face corners) of `raw` whose
// vertices are all bound with weight >= 0.999 to one of `bones`; returns the
// number of vertices removed and fills `kept` (old index -> new, -1 if removed).
// Vertices keep their order, faces are remapped.
int DropRigidComponents(const std::vector<int>& bones, RawMesh* raw, std::vector<int>* kept) {
  const int n = static_cast<int>(raw->positions.size());
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  for (const Eigen::Vector3i& f : raw->faces) {
    for (int k = 1; k < 3; ++k) {
      const int ra = FindRoot(parent, f[0]), rb = FindRoot(parent, f[k]);
      if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);
    }
  }
  // A component survives if any of its vertices is not rigid on a listed bone.
  std::vector<char> keep(n, 0);
  for (int v = 0; v < n; ++v) {
    bool rigid = false;
    for (const auto& [joint, w] : raw->weights[v]) {
      if (w >= 0.999f && std::find(bones.begin(), bones.end(), joint) != bones.end()) rigid = true;
    }
    if (!rigid) keep[FindRoot(parent, v)] = 1;
  }
  std::vector<int> old_to_new(n, -1);
  RawMesh out;
  for (int v = 0; v < n; ++v) {
    if (!keep[FindRoot(parent, v)]) continue;
    old_to_new[v] = static_cast<int>(out.positions.size());
    out.positions.push_back(raw->positions[v]);
    out.weights.push_back(raw->weights[v]);
  }
  for (const Eigen::Vector3i& f : raw->faces) {
    if (old_to_new[f[0]] < 0) continue;  // whole components go, so one corner decides
    out.faces.emplace_back(old_to_new[f[0]], old_to_new[f[1]], old_to_new[f[2]]);
  }
  const int removed = n - static_cast<int>(out.positions.size());
  *raw = std::move(out);
  *kept = std::move(old_to_new);
  return removed;
}

}  // namespace

int Skeleton::FindJoint(std::string_view name) const {
  for (int j = 0; j < num_joints(); ++j) {
    if (joint_names[j] == name) return j;
  }
  return -1;
}

namespace {

// The assimp readers of the formats character.h documents (aiImporterDesc::mName of
// assimp 5.2). Every other reader is removed before a file is read: a character file is
// untrusted input, and each reader is attack surface. assimp's BVH reader, for one, leaks
// its nodes when it throws on a bad file and has a known use-after-free (assimp issue
// 6219); BVH has no mesh, so it could only ever be rejected after parsing. glTF 1.0,
// OBJ, PLY, STL and the other static-mesh formats carry no skin.
constexpr const char* kCharacterReaders[] = {
    "glTF2 Importer",
    "Autodesk FBX Importer",
    "Collada Importer",
    "Direct3D XFile Importer",
    "BlitzBasic 3D Importer",
    "Inter-Quake Model Importer",
    "Doom 3 / MD5 Mesh Importer",
    "Valve SMD Importer",
    "Ogre3D Mesh Importer",
};

constexpr char kCharacterFormatsHelp[] =
    "character formats: .glb .gltf (glTF 2.0), .fbx, .dae, .x, .b3d, .iqm, .md5mesh, .smd, "
    ".mesh.xml";

// Deletes every reader of `importer` that kCharacterReaders does not name.
void KeepOnlyCharacterReaders(Assimp::Importer& importer) {
  for (size_t i = importer.GetImporterCount(); i-- > 0;) {
    const aiImporterDesc* info = importer.GetImporterInfo(i);
    const std::string_view name = info != nullptr ? info->mName : "";
    if (std::find(std::begin(kCharacterReaders), std::end(kCharacterReaders), name) !=
        std::end(kCharacterReaders)) {
      continue;
    }
    Assimp::BaseImporter* reader = importer.GetImporter(i);
    // UnregisterLoader only forgets the reader; the Importer deletes those it still holds.
    importer.UnregisterLoader(reader);
    delete reader;
  }
}

// The importer as LoadCharacter and LoadCharacterFromMemory use it.
void ConfigureImporter(Assimp::Importer& importer) {
  KeepOnlyCharacterReaders(importer);
  // Bones without weights still carry the bind matrix of a joint that other
  // joints hang from; without it the rest-pose local transforms would come from
  // node transforms, which are not the bind pose in every file.
  importer.SetPropertyBool(AI_CONFIG_IMPORT_REMOVE_EMPTY_BONES, false);
  // FBX pivots would otherwise become extra, separately animated helper nodes.
  importer.SetPropertyBool(AI_CONFIG_IMPORT_FBX_PRESERVE_PIVOTS, false);
}

// --- glTF nodes that share a name ---------------------------------------------------
//
// glTF refers to nodes by index (skins list joint indices, animation channels target an
// index) and lets names repeat; exporters of stylised humanoids repeat bone names. assimp's
// glTF reader keeps the names and hands bones and channels over by name only, so repeated
// names would be ambiguous (CharacterFromScene refused them). Before assimp reads a glTF,
// the later nodes of a repeated name are renamed "<name>#2", "#3", … (first free), in
// node order; the name assimp gives a nameless node ("nodes[i]") counts as a name.

constexpr uint32_t kGlbMagic = 0x46546C67;      // "glTF"
constexpr uint32_t kGlbJsonChunk = 0x4E4F534A;  // "JSON"
// Deeper JSON is left to assimp: nlohmann's dump recurses once per level.
constexpr int kMaxJsonDepth = 64;

uint32_t ReadU32(std::string_view bytes, size_t at) {
  uint32_t v = 0;
  std::memcpy(&v, bytes.data() + at, 4);  // GLB is little-endian, as is every target here
  return v;
}

void WriteU32(std::string& bytes, size_t at, uint32_t v) { std::memcpy(bytes.data() + at, &v, 4); }

// The JSON with unique node names, or nullopt if its names are unique already (or it is not
// a glTF JSON document we can rewrite).
std::optional<std::string> UniqueNodeNamesInJson(std::string_view text) {
  int depth = 0;
  const nlohmann::json::parser_callback_t track = [&depth](int d, nlohmann::json::parse_event_t,
                                                           nlohmann::json&) {
    depth = std::max(depth, d);
    return true;
  };
  nlohmann::json doc = nlohmann::json::parse(text.begin(), text.end(), track,
                                             /*allow_exceptions=*/false);
  if (doc.is_discarded() || !doc.is_object() || depth > kMaxJsonDepth) return std::nullopt;
  auto nodes = doc.find("nodes");
  if (nodes == doc.end() || !nodes->is_array()) return std::nullopt;
  std::vector<std::string> names(nodes->size());
  for (size_t i = 0; i < nodes->size(); ++i) {
    const nlohmann::json& node = (*nodes)[i];
    const auto name = node.is_object() ? node.find("name") : node.end();
    names[i] = node.is_object() && name != node.end() && name->is_string() &&
                       !name->get_ref<const std::string&>().empty()
                   ? name->get<std::string>()
                   : absl::StrCat("nodes[", i, "]");
  }
  const std::set<std::string> taken(names.begin(), names.end());
  if (taken.size() == names.size()) return std::nullopt;
  std::set<std::string> used;
  for (size_t i = 0; i < names.size(); ++i) {
    if (used.insert(names[i]).second) continue;
    if (!(*nodes)[i].is_object()) return std::nullopt;
    std::string unique;
    for (int k = 2;; ++k) {
      unique = absl::StrCat(names[i], "#", k);
      if (!taken.count(unique) && !used.count(unique)) break;
    }
    used.insert(unique);
    (*nodes)[i]["name"] = unique;
  }
  // replace: a string that is not UTF-8 must not throw here (assimp then judges the file).
  return doc.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

// A binary glTF's container is checked before assimp sees it: assimp allocates a chunk's
// declared length before comparing it with the file (fuzz/character_fuzzer: a JSON chunk
// "4294913436 bytes long" in a 213 kB file asked for 4 GB). OK for bytes that are not GLB.
absl::Status CheckGlbContainer(std::string_view bytes, const std::string& file) {
  if (bytes.size() < 4 || ReadU32(bytes, 0) != kGlbMagic) return absl::OkStatus();
  if (bytes.size() < 12) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": binary glTF ends inside its 12-byte header"));
  }
  const uint64_t total = ReadU32(bytes, 8);
  if (total > bytes.size()) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": binary glTF header says ", total,
                                                   " bytes, the file has ", bytes.size()));
  }
  for (uint64_t at = 12, chunk = 0; at < total; ++chunk) {
    if (total - at < 8) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": binary glTF chunk ", chunk, " at byte ", at,
                       " ends inside its 8-byte header (length ", total, ")"));
    }
    const uint64_t length = ReadU32(bytes, at);
    if (length > total - at - 8) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": binary glTF chunk ", chunk, " at byte ", at, " says ", length,
                       " bytes, past the end of the ", total, "-byte file"));
    }
    at += 8 + length;
  }
  return absl::OkStatus();
}

// `bytes` of a .gltf (JSON) or .glb (binary container) file with unique node names, or
// nullopt when nothing needs renaming or the bytes are neither (assimp reports those).
std::optional<std::string> WithUniqueGltfNodeNames(std::string_view bytes) {
  if (bytes.size() >= 20 && ReadU32(bytes, 0) == kGlbMagic) {
    // header: magic, version, total length; then chunk 0: length, type, data.
    const uint32_t json_length = ReadU32(bytes, 12);
    if (ReadU32(bytes, 16) != kGlbJsonChunk || json_length > bytes.size() - 20) return std::nullopt;
    std::optional<std::string> json = UniqueNodeNamesInJson(bytes.substr(20, json_length));
    if (!json.has_value()) return std::nullopt;
    json->append((4 - json->size() % 4) % 4, ' ');  // chunks are 4-byte aligned
    std::string out(bytes.substr(0, 20));
    out += *json;
    out += bytes.substr(20 + json_length);
    WriteU32(out, 8, static_cast<uint32_t>(out.size()));
    WriteU32(out, 12, static_cast<uint32_t>(json->size()));
    return out;
  }
  return UniqueNodeNamesInJson(bytes);
}

// Serves one file's bytes from memory and every other file from disk: a .gltf rewritten by
// WithUniqueGltfNodeNames still finds its external buffers and images beside it.
class OneFileFromMemory final : public Assimp::DefaultIOSystem {
 public:
  OneFileFromMemory(std::string path, std::string bytes)
      : path_(std::move(path)), bytes_(std::move(bytes)) {}

  bool Exists(const char* file) const override {
    return IsTheFile(file) || DefaultIOSystem::Exists(file);
  }
  Assimp::IOStream* Open(const char* file, const char* mode) override {
    if (IsTheFile(file)) {
      return new Assimp::MemoryIOStream(reinterpret_cast<const uint8_t*>(bytes_.data()),
                                        bytes_.size());
    }
    return DefaultIOSystem::Open(file, mode);
  }

 private:
  bool IsTheFile(const char* file) const { return ComparePaths(file, path_.c_str()); }

  const std::string path_;
  const std::string bytes_;
};

bool IsGltfExtension(const std::string& lower_extension) {
  return lower_extension == ".gltf" || lower_extension == ".glb";
}

// No other post-processing: vertex merging, the bind pose and node transforms
// are ours (aiProcess_PreTransformVertices would discard the bones).
constexpr unsigned kImportFlags = aiProcess_Triangulate;

// The character of an imported scene. `file` names it in messages, `extension` is its
// lower-case extension with the dot (".x" changes how skins are anchored), `name`
// becomes Character::name.
absl::StatusOr<Character> CharacterFromScene(const aiScene* scene, const std::string& file,
                                             const std::string& extension, std::string name,
                                             const CharacterLoadOptions& options) {
  NodeTable table;
  table.Add(scene->mRootNode, -1);
  const int num_nodes = static_cast<int>(table.nodes.size());

  auto find_node = [&](const std::string& name, const char* what) -> absl::StatusOr<int> {
    const auto it = table.by_name.find(name);
    if (it == table.by_name.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(file, ": ", what, " '", name, "' names no node of the scene"));
    }
    if (table.name_count[name] > 1) {
      // glTF files are renamed before assimp reads them (WithUniqueGltfNodeNames); in the
      // other formats assimp hands over only the name, so which node is meant is unknown.
      return absl::InvalidArgumentError(absl::StrCat(file, ": ", what, " '", name, "' matches ",
                                                     table.name_count[name],
                                                     " nodes; bone names must be unique"));
    }
    return it->second;
  };

  // Skin joints and their rest world transforms. A skinned mesh's vertices are
  // in the space of its node, so a joint's rest world transform is that node's
  // world transform times the inverse of the joint's inverse bind matrix (the
  // first mesh instance that lists the joint defines it). The node transforms of
  // the joints themselves are not used: they are not the bind pose in every file.
  //
  // DirectX is the exception: D3DX skins a mesh with offset · combined bone
  // matrix and ignores the transform of the frame that holds a skinned mesh, so
  // its vertices are in the space of the frame hierarchy's top (assimp's root
  // node). The exporters of BCN_Epileptic.X and Testwuson.X put a Z-up→Y-up
  // rotation (and, for BCN's head, a translation) on those frames; anchoring
  // there would turn the rest pose away from the clips' frames, which the bone
  // frames alone define, and give joints first listed by the head a different
  // anchor from the others.
  const bool skin_ignores_mesh_node = extension == ".x";
  auto skinned_mesh_space = [&](int mesh_node) {
    return skin_ignores_mesh_node ? table.global[0] : table.global[mesh_node];
  };
  std::vector<char> is_skin(num_nodes, 0);
  std::vector<std::optional<Affine3d>> skin_bind_world(num_nodes);
  for (int n = 0; n < num_nodes; ++n) {
    const aiNode* node = table.nodes[n];
    for (unsigned k = 0; k < node->mNumMeshes; ++k) {
      const aiMesh* mesh = scene->mMeshes[node->mMeshes[k]];
      for (unsigned b = 0; b < mesh->mNumBones; ++b) {
        const aiBone* bone = mesh->mBones[b];
        ASSIGN_OR_RETURN(const int joint_node, find_node(bone->mName.C_Str(), "bone"));
        const Affine3d off = ToEigen(bone->mOffsetMatrix);
        if (!IsFiniteAffine(off) || std::abs(off.linear().determinant()) < 1e-15) {
          return absl::InvalidArgumentError(
              absl::StrCat(file, ": inverse bind matrix of bone '", bone->mName.C_Str(),
                           "' in mesh '", mesh->mName.C_Str(), "' is singular or not finite"));
        }
        is_skin[joint_node] = 1;
        if (!skin_bind_world[joint_node])
          skin_bind_world[joint_node] = skinned_mesh_space(n) * off.inverse();
      }
    }
  }
  if (std::find(is_skin.begin(), is_skin.end(), 1) == is_skin.end()) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, " has no skinned mesh (no bones): not a character"));
  }

  // Joints: skin nodes plus the nodes on a path between two of them, in
  // pre-order so that parents precede children.
  std::vector<char> included = is_skin;
  for (int n = 0; n < num_nodes; ++n) {
    if (!is_skin[n]) continue;
    std::vector<int> path;
    int p = table.parent[n];
    while (p >= 0 && !is_skin[p]) {
      path.push_back(p);
      p = table.parent[p];
    }
    if (p >= 0) {
      for (int q : path) included[q] = 1;
    }
  }
  std::vector<int> joint_of_node(num_nodes, -1);
  std::vector<int> node_of_joint;
  for (int n = 0; n < num_nodes; ++n) {
    if (!included[n]) continue;
    joint_of_node[n] = static_cast<int>(node_of_joint.size());
    node_of_joint.push_back(n);
  }
  const int num_joints = static_cast<int>(node_of_joint.size());
  auto nearest_joint_above = [&](int node) {
    for (int p = node; p >= 0; p = table.parent[p]) {
      if (joint_of_node[p] >= 0) return joint_of_node[p];
    }
    return -1;
  };

  Character character;
  character.name = std::move(name);
  Skeleton& skeleton = character.skeleton;
  skeleton.joint_names.resize(num_joints);
  skeleton.parents.resize(num_joints);
  skeleton.rest_local.resize(num_joints);
  skeleton.inverse_bind.resize(num_joints);
  skeleton.root_offset.assign(num_joints, Eigen::Affine3f::Identity());
  skeleton.node_translation.resize(num_joints);
  skeleton.node_rotation.resize(num_joints);
  skeleton.node_scale.resize(num_joints);

  std::vector<Affine3d> bind_world(num_joints);
  for (int j = 0; j < num_joints; ++j) {
    const int node = node_of_joint[j];
    const int parent_joint = table.parent[node] >= 0 ? nearest_joint_above(table.parent[node]) : -1;
    skeleton.joint_names[j] = NodeName(table.nodes[node]);
    skeleton.parents[j] = parent_joint;
    const Affine3d node_local = ToEigen(table.nodes[node]->mTransformation);
    if (skin_bind_world[node]) {
      bind_world[j] = *skin_bind_world[node];
    } else {
      // Path nodes always have a skin joint above them.
      bind_world[j] = bind_world[parent_joint] * node_local;
    }
    if (parent_joint < 0) {
      const int above = table.parent[node];
      if (above >= 0) skeleton.root_offset[j] = table.global[above].cast<float>();
      skeleton.rest_local[j] = bind_world[j].cast<float>();
    } else {
      skeleton.rest_local[j] = (bind_world[parent_joint].inverse() * bind_world[j]).cast<float>();
    }
    skeleton.inverse_bind[j] = bind_world[j].inverse().cast<float>();
    aiVector3D scaling, position;
    aiQuaternion rotation;
    table.nodes[node]->mTransformation.Decompose(scaling, rotation, position);
    skeleton.node_translation[j] = Eigen::Vector3f(position.x, position.y, position.z);
    skeleton.node_rotation[j] =
        Eigen::Quaternionf(rotation.w, rotation.x, rotation.y, rotation.z).normalized();
    skeleton.node_scale[j] = Eigen::Vector3f(scaling.x, scaling.y, scaling.z);
  }

  // Size before allocation: a node may instance a mesh that other nodes instance too, so a
  // small file can expand to far more vertices than it stores (found by
  // fuzz/character_fuzzer: an out-of-memory, not an error). Count what the loop below would
  // append and refuse past the limits, naming them.
  int64_t scene_vertices = 0, scene_faces = 0;
  for (int n = 0; n < num_nodes; ++n) {
    for (unsigned k = 0; k < table.nodes[n]->mNumMeshes; ++k) {
      const aiMesh* mesh = scene->mMeshes[table.nodes[n]->mMeshes[k]];
      scene_vertices += mesh->mNumVertices;
      scene_faces += mesh->mNumFaces;
    }
  }
  if (scene_vertices > options.limits.max_vertices) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": the scene's meshes have ", scene_vertices, " vertices (instances counted), above",
        " the limit of ", options.limits.max_vertices, " (CharacterLoadOptions::limits)"));
  }
  if (scene_faces > options.limits.max_faces) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": the scene's meshes have ", scene_faces, " faces (instances counted), above",
        " the limit of ", options.limits.max_faces, " (CharacterLoadOptions::limits)"));
  }
  if (num_joints > options.max_joints) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": the skeleton has ", num_joints, " joints, above the limit of ",
                     options.max_joints, " (CharacterLoadOptions::max_joints)"));
  }
  if (scene_vertices * num_joints > options.max_weight_entries) {
    return absl::InvalidArgumentError(absl::StrCat(
        file, ": ", scene_vertices, " vertices x ", num_joints,
        " joints = ", scene_vertices * num_joints, " skinning weights, above the limit of ",
        options.max_weight_entries, " (CharacterLoadOptions::max_weight_entries)"));
  }

  // Meshes, in node order.
  RawMesh raw;
  CharacterLoadReport& report = character.report;
  std::vector<MeshSource>& sources = character.sources;
  std::vector<int> source_base;  // per source: its first raw vertex, -1 if dropped
  for (int n = 0; n < num_nodes; ++n) {
    const aiNode* node = table.nodes[n];
    for (unsigned k = 0; k < node->mNumMeshes; ++k) {
      const aiMesh* mesh = scene->mMeshes[node->mMeshes[k]];
      const std::string label = absl::StrCat(NodeName(node), "/", mesh->mName.C_Str(), " (",
                                             mesh->mNumVertices, " vertices, ");
      const int base = static_cast<int>(raw.positions.size());
      const int nv = static_cast<int>(mesh->mNumVertices);
      sources.emplace_back();
      MeshSource& source = sources.back();
      source.node_name = NodeName(node);
      source.mesh_name = mesh->mName.C_Str();
      source.scene_node = n;
      source.mesh_index = static_cast<int>(node->mMeshes[k]);
      source.rest_vertex.assign(nv, -1);
      source.dominant_joint.assign(nv, -1);
      source_base.push_back(base);
      if (mesh->mNumBones > 0) {
        source.binding = MeshSource::Binding::kSkinned;
        source.to_rest = skinned_mesh_space(n).cast<float>();
        std::vector<Affine3d> skin(mesh->mNumBones);
        std::vector<int> bone_joint(mesh->mNumBones);
        for (unsigned b = 0; b < mesh->mNumBones; ++b) {
          const int bnode = table.by_name.at(mesh->mBones[b]->mName.C_Str());
          bone_joint[b] = joint_of_node[bnode];
          skin[b] = bind_world[bone_joint[b]] * ToEigen(mesh->mBones[b]->mOffsetMatrix);
        }
        std::vector<std::vector<std::pair<int, float>>> vw(nv);
        std::vector<std::vector<int>> vb(nv);
        for (unsigned b = 0; b < mesh->mNumBones; ++b) {
          const aiBone* bone = mesh->mBones[b];
          for (unsigned w = 0; w < bone->mNumWeights; ++w) {
            const aiVertexWeight& vwt = bone->mWeights[w];
            if (vwt.mWeight <= 0 || vwt.mVertexId >= mesh->mNumVertices) continue;
            vw[vwt.mVertexId].emplace_back(bone_joint[b], vwt.mWeight);
            vb[vwt.mVertexId].push_back(static_cast<int>(b));
          }
        }
        for (int v = 0; v < nv; ++v) {
          const aiVector3D& p = mesh->mVertices[v];
          const Eigen::Vector3d x(p.x, p.y, p.z);
          double total = 0;
          for (const auto& [joint, w] : vw[v]) total += w;
          Eigen::Vector3d pos = Eigen::Vector3d::Zero();
          std::vector<std::pair<int, float>> weights;
          if (total <= 0) {
            // No weights: keep the vertex where the mesh space puts it and let
            // the first root carry it, rather than collapsing it to the origin.
            ++report.unweighted_vertices;
            pos = skinned_mesh_space(n) * x;
            weights.emplace_back(0, 1.0f);
          } else {
            for (size_t i = 0; i < vw[v].size(); ++i) {
              const double w = vw[v][i].second / total;
              pos += w * (skin[vb[v][i]] * x);
              weights.emplace_back(vw[v][i].first, static_cast<float>(w));
            }
          }
          raw.positions.push_back(pos.cast<float>());
          source.dominant_joint[v] =
              std::max_element(weights.begin(), weights.end(), [](const auto& a, const auto& b) {
                return a.second < b.second;
              })->first;
          raw.weights.push_back(std::move(weights));
        }
        report.kept_meshes.push_back(absl::StrCat(label, "skinned)"));
      } else {
        const int joint = nearest_joint_above(n);
        Affine3d to_world = table.global[n];
        int bound = 0;
        if (joint >= 0) {
          const int jnode = node_of_joint[joint];
          to_world = bind_world[joint] * table.global[jnode].inverse() * table.global[n];
          source.joint = joint;
          source.to_rest = to_world.cast<float>();
          source.dominant_joint.assign(nv, joint);
          if (options.drop_held_props &&
              HangsFromHeldPropJoint(table, jnode, n, options.held_prop_joint_names)) {
            source.binding = MeshSource::Binding::kDropped;
            source.drop_reason =
                absl::StrCat("held prop under joint '", skeleton.joint_names[joint], "'");
            report.dropped_meshes.push_back(absl::StrCat(label, source.drop_reason, ")"));
            source_base.back() = -1;
            continue;
          }
          source.binding = MeshSource::Binding::kRigid;
          bound = joint;
          report.kept_meshes.push_back(
              absl::StrCat(label, "rigid on joint '", skeleton.joint_names[joint], "')"));
        } else {
          source.binding = MeshSource::Binding::kStatic;
          source.joint = 0;
          source.to_rest = to_world.cast<float>();
          source.dominant_joint.assign(nv, 0);
          report.kept_meshes.push_back(absl::StrCat(label, "static, on joint 0)"));
        }
        for (int v = 0; v < nv; ++v) {
          const aiVector3D& p = mesh->mVertices[v];
          raw.positions.push_back((to_world * Eigen::Vector3d(p.x, p.y, p.z)).cast<float>());
          raw.weights.push_back({{bound, 1.0f}});
        }
      }
      for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
        const aiFace& face = mesh->mFaces[f];
        if (face.mNumIndices != 3) {
          ++report.dropped_faces;
          continue;
        }
        raw.faces.emplace_back(base + static_cast<int>(face.mIndices[0]),
                               base + static_cast<int>(face.mIndices[1]),
                               base + static_cast<int>(face.mIndices[2]));
      }
    }
  }
  if (raw.faces.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(file, " has no triangles in its kept meshes"));
  }

  report.source_vertices = static_cast<int>(raw.positions.size());
  // Raw vertex (as appended above) -> vertex after held_prop_bones, -1 if removed.
  std::vector<int> after_drop(raw.positions.size());
  std::iota(after_drop.begin(), after_drop.end(), 0);
  if (!options.held_prop_bones.empty()) {
    std::vector<int> bones;
    for (const std::string& name : options.held_prop_bones) {
      const int joint = skeleton.FindJoint(name);
      if (joint < 0) {
        return absl::InvalidArgumentError(absl::StrCat(
            file, ": CharacterLoadOptions::held_prop_bones names '", name, "', not a joint"));
      }
      bones.push_back(joint);
    }
    report.dropped_prop_vertices = DropRigidComponents(bones, &raw, &after_drop);
    if (report.dropped_prop_vertices > 0) {
      report.dropped_meshes.push_back(absl::StrCat(
          report.dropped_prop_vertices, " vertices of skinned meshes rigidly on held_prop_bones"));
    }
  }
  const int num_raw = static_cast<int>(raw.positions.size());
  Eigen::MatrixXf dense = Eigen::MatrixXf::Zero(num_raw, num_joints);
  for (int v = 0; v < num_raw; ++v) {
    for (const auto& [joint, w] : raw.weights[v]) dense(v, joint) += w;
  }
  std::vector<int> old_to_new(num_raw);
  std::vector<int> representative;
  if (options.merge_seam_vertices) {
    Eigen::Vector3f lo = raw.positions[0], hi = raw.positions[0];
    for (const Eigen::Vector3f& p : raw.positions) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    const float position_tolerance = options.seam_position_tolerance * (hi - lo).norm();
    old_to_new =
        MergeSeams(raw, dense, position_tolerance, options.seam_weight_tolerance, &representative);
  } else {
    std::iota(old_to_new.begin(), old_to_new.end(), 0);
    representative = old_to_new;
  }
  const int num_vertices = static_cast<int>(representative.size());
  report.merged_vertices = num_raw - num_vertices;
  for (size_t s = 0; s < sources.size(); ++s) {
    if (source_base[s] < 0) continue;
    for (int v = 0; v < sources[s].num_vertices(); ++v) {
      const int kept = after_drop[source_base[s] + v];
      sources[s].rest_vertex[v] = kept < 0 ? -1 : old_to_new[kept];
    }
  }
  character.rest.vertices.resize(num_vertices, 3);
  character.weights.resize(num_vertices, num_joints);
  for (int v = 0; v < num_vertices; ++v) {
    character.rest.vertices.row(v) = raw.positions[representative[v]].transpose();
    character.weights.row(v) = dense.row(representative[v]);
  }
  std::vector<Eigen::Vector3i> faces;
  faces.reserve(raw.faces.size());
  for (const Eigen::Vector3i& f : raw.faces) {
    const Eigen::Vector3i g(old_to_new[f[0]], old_to_new[f[1]], old_to_new[f[2]]);
    if (g[0] == g[1] || g[1] == g[2] || g[0] == g[2]) {
      ++report.dropped_faces;
      continue;
    }
    faces.push_back(g);
  }
  if (faces.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(file, ": all ", raw.faces.size(),
                     " triangles are degenerate once coincident vertices are merged"));
  }
  character.rest.faces.resize(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f) character.rest.faces.row(f) = faces[f].transpose();

  // Clips.
  for (unsigned a = 0; a < scene->mNumAnimations; ++a) {
    const aiAnimation* anim = scene->mAnimations[a];
    // assimp's documented meaning of 0 ticks per second: unknown, assume 25.
    const double ticks = anim->mTicksPerSecond > 0 ? anim->mTicksPerSecond : 25.0;
    AnimationClip clip;
    clip.name = anim->mName.C_Str();
    clip.tracks.resize(num_joints);
    double first = std::numeric_limits<double>::infinity();
    double last = 0;
    for (unsigned c = 0; c < anim->mNumChannels; ++c) {
      const aiNodeAnim* channel = anim->mChannels[c];
      const auto it = table.by_name.find(channel->mNodeName.C_Str());
      if (it == table.by_name.end() || joint_of_node[it->second] < 0) {
        ++report.ignored_channels;
        continue;
      }
      JointTrack& track = clip.tracks[joint_of_node[it->second]];
      for (unsigned k = 0; k < channel->mNumPositionKeys; ++k) {
        const aiVectorKey& key = channel->mPositionKeys[k];
        track.translation_times.push_back(key.mTime / ticks);
        track.translations.emplace_back(key.mValue.x, key.mValue.y, key.mValue.z);
      }
      for (unsigned k = 0; k < channel->mNumRotationKeys; ++k) {
        const aiQuatKey& key = channel->mRotationKeys[k];
        track.rotation_times.push_back(key.mTime / ticks);
        track.rotations.push_back(
            Eigen::Quaternionf(key.mValue.w, key.mValue.x, key.mValue.y, key.mValue.z)
                .normalized());
      }
      for (unsigned k = 0; k < channel->mNumScalingKeys; ++k) {
        const aiVectorKey& key = channel->mScalingKeys[k];
        track.scale_times.push_back(key.mTime / ticks);
        track.scales.emplace_back(key.mValue.x, key.mValue.y, key.mValue.z);
      }
      // Interpolate and the clip's range need ascending, finite key times; assimp passes
      // on whatever the file says (glTF requires increasing times, a broken file may not
      // have them), and a second channel for the same node would append its keys.
      const std::pair<const std::vector<double>*, const char*> components[] = {
          {&track.translation_times, "translation"},
          {&track.rotation_times, "rotation"},
          {&track.scale_times, "scale"}};
      for (const auto& [times, what] : components) {
        for (size_t k = 0; k < times->size(); ++k) {
          if (!std::isfinite((*times)[k]) || (k > 0 && (*times)[k] < (*times)[k - 1])) {
            return absl::InvalidArgumentError(
                absl::StrCat(file, ": clip '", clip.name, "' keys ", what, " of node '",
                             channel->mNodeName.C_Str(), "' at time ", (*times)[k], " (key ", k,
                             k > 0 ? absl::StrCat(", after ", (*times)[k - 1]) : std::string(),
                             "): key times must be finite and ascending, one channel per node"));
          }
        }
        if (times->empty()) continue;
        first = std::min(first, times->front());
        last = std::max(last, times->back());
      }
    }
    clip.start_s = std::isfinite(first) ? first : 0.0;
    clip.duration_s = last > 0 ? last : anim->mDuration / ticks;
    character.clips.push_back(std::move(clip));
  }
  return character;
}

}  // namespace

namespace internal {
void ConfigureCharacterImporter(Assimp::Importer& importer) { ConfigureImporter(importer); }
unsigned CharacterImportFlags() { return kImportFlags; }
}  // namespace internal

absl::StatusOr<Character> LoadCharacter(const std::filesystem::path& path,
                                        const CharacterLoadOptions& options) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    return absl::NotFoundError(absl::StrCat("character file ", file, " does not exist"));
  }
  Assimp::Importer importer;
  ConfigureImporter(importer);
  const std::string extension = absl::AsciiStrToLower(path.extension().string());
  char magic[4] = {};
  std::ifstream(path, std::ios::binary).read(magic, sizeof(magic));
  if (IsGltfExtension(extension) || ReadU32(std::string_view(magic, 4), 0) == kGlbMagic) {
    std::ifstream in(path, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    RETURN_IF_ERROR(CheckGlbContainer(bytes, file));
    if (std::optional<std::string> unique = WithUniqueGltfNodeNames(bytes)) {
      importer.SetIOHandler(new OneFileFromMemory(file, *std::move(unique)));  // importer owns it
    }
  }
  const aiScene* scene = importer.ReadFile(file, kImportFlags);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat("assimp cannot read character file ", file, ": ",
                                                   importer.GetErrorString(), " (",
                                                   kCharacterFormatsHelp, ")"));
  }
  return CharacterFromScene(scene, file, extension, path.stem().string(), options);
}

absl::StatusOr<Character> LoadCharacterFromMemory(std::string_view bytes,
                                                  std::string_view extension, std::string_view name,
                                                  const CharacterLoadOptions& options) {
  const std::string lower = absl::AsciiStrToLower(std::string(extension));
  const std::string ext = lower.empty() || lower[0] == '.' ? lower : absl::StrCat(".", lower);
  const std::string file =
      absl::StrCat(std::string(name), " (", ext.empty() ? "no extension" : ext, " bytes)");
  if (bytes.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("character ", file, " is empty"));
  }
  Assimp::Importer importer;
  ConfigureImporter(importer);
  // assimp picks the reader by the hint (the extension without its dot), then by content;
  // glTF without a hint is recognised by its content here too.
  const std::string hint = ext.empty() ? std::string() : ext.substr(1);
  RETURN_IF_ERROR(CheckGlbContainer(bytes, file));
  std::optional<std::string> unique;
  if (IsGltfExtension(ext) || ext.empty()) unique = WithUniqueGltfNodeNames(bytes);
  if (unique.has_value()) bytes = *unique;
  const aiScene* scene =
      importer.ReadFileFromMemory(bytes.data(), bytes.size(), kImportFlags, hint.c_str());
  if (scene == nullptr || scene->mRootNode == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat("assimp cannot read character ", file, ": ",
                                                   importer.GetErrorString(), " (",
                                                   kCharacterFormatsHelp, ")"));
  }
  return CharacterFromScene(scene, file, ext, std::string(name), options);
}

std::vector<Eigen::Affine3f> SampleClipLocal(const Character& character, int clip_index,
                                             double time_s) {
  assert(clip_index >= 0 && clip_index < static_cast<int>(character.clips.size()));
  const Skeleton& skeleton = character.skeleton;
  const AnimationClip& clip = character.clips[clip_index];
  auto lerp = [](const Eigen::Vector3f& a, const Eigen::Vector3f& b, float t) {
    return Eigen::Vector3f(a + t * (b - a));
  };
  auto slerp = [](const Eigen::Quaternionf& a, const Eigen::Quaternionf& b, float t) {
    return a.slerp(t, b);
  };
  std::vector<Eigen::Affine3f> local(skeleton.num_joints());
  for (int j = 0; j < skeleton.num_joints(); ++j) {
    const JointTrack& track = clip.tracks[j];
    const Eigen::Vector3f t =
        track.translations.empty()
            ? skeleton.node_translation[j]
            : Interpolate(track.translation_times, track.translations, time_s, lerp);
    const Eigen::Quaternionf r =
        track.rotations.empty() ? skeleton.node_rotation[j]
                                : Interpolate(track.rotation_times, track.rotations, time_s, slerp);
    const Eigen::Vector3f s = track.scales.empty()
                                  ? skeleton.node_scale[j]
                                  : Interpolate(track.scale_times, track.scales, time_s, lerp);
    Eigen::Affine3f trs = Eigen::Affine3f::Identity();
    trs.translate(t).rotate(r.normalized()).scale(s);
    local[j] = skeleton.root_offset[j] * trs;
  }
  return local;
}

std::vector<Eigen::Affine3f> WorldTransforms(const Skeleton& skeleton,
                                             const std::vector<Eigen::Affine3f>& local) {
  assert(static_cast<int>(local.size()) == skeleton.num_joints());
  std::vector<Eigen::Affine3f> world(local.size());
  for (size_t j = 0; j < local.size(); ++j) {
    const int parent = skeleton.parents[j];
    world[j] = parent < 0 ? local[j] : world[parent] * local[j];
  }
  return world;
}

Vertices SkinVertices(const Character& character, const std::vector<Eigen::Affine3f>& world) {
  const int num_joints = character.skeleton.num_joints();
  assert(static_cast<int>(world.size()) == num_joints);
  // Blend the J skinning matrices per vertex with one GEMM (N×J · J×12), then
  // apply each vertex's blended 3×4 matrix.
  Eigen::Matrix<float, Eigen::Dynamic, 12, Eigen::RowMajor> skin(num_joints, 12);
  for (int j = 0; j < num_joints; ++j) {
    const Eigen::Matrix<float, 3, 4, Eigen::RowMajor> m =
        (world[j] * character.skeleton.inverse_bind[j]).matrix().topRows<3>();
    skin.row(j) = Eigen::Map<const Eigen::Matrix<float, 1, 12>>(m.data());
  }
  const Eigen::Matrix<float, Eigen::Dynamic, 12, Eigen::RowMajor> blended =
      character.weights * skin;
  const Vertices& rest = character.rest.vertices;
  Vertices out(rest.rows(), 3);
  for (Eigen::Index i = 0; i < rest.rows(); ++i) {
    const Eigen::Map<const Eigen::Matrix<float, 3, 4, Eigen::RowMajor>> m(blended.row(i).data());
    out.row(i) = (m.leftCols<3>() * rest.row(i).transpose() + m.col(3)).transpose();
  }
  return out;
}

Vertices SkinVerticesNaive(const Character& character, const std::vector<Eigen::Affine3f>& world) {
  const int num_joints = character.skeleton.num_joints();
  const Vertices& rest = character.rest.vertices;
  Vertices out = Vertices::Zero(rest.rows(), 3);
  for (Eigen::Index i = 0; i < rest.rows(); ++i) {
    const Eigen::Vector3f v = rest.row(i).transpose();
    Eigen::Vector3f sum = Eigen::Vector3f::Zero();
    for (int j = 0; j < num_joints; ++j) {
      const float w = character.weights(i, j);
      if (w != 0) sum += w * (world[j] * (character.skeleton.inverse_bind[j] * v));
    }
    out.row(i) = sum.transpose();
  }
  return out;
}

Vertices PoseAtTime(const Character& character, int clip_index, double time_s) {
  return SkinVertices(character, WorldTransforms(character.skeleton,
                                                 SampleClipLocal(character, clip_index, time_s)));
}

int FindClip(const Character& character, std::string_view name) {
  for (size_t c = 0; c < character.clips.size(); ++c) {
    if (character.clips[c].name == name) return static_cast<int>(c);
  }
  return -1;
}

}  // namespace rigless
