#include "core/io/character.h"

#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "core/io/mesh_io.h"
#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

namespace fs = std::filesystem;

// Distance from each row of `query` to its nearest row of `points`. Brute force
// in blocks: squared distances by one double GEMM per block, then the exact
// distance to the chosen neighbour (the GEMM form cancels badly for tiny
// distances).
Eigen::VectorXd NearestDistances(const Vertices& query, const Vertices& points) {
  const Eigen::MatrixXd p = points.cast<double>();
  const Eigen::RowVectorXd p_norm = p.rowwise().squaredNorm().transpose();
  Eigen::VectorXd out(query.rows());
  constexpr Eigen::Index kBlock = 256;
  for (Eigen::Index begin = 0; begin < query.rows(); begin += kBlock) {
    const Eigen::Index rows = std::min(kBlock, query.rows() - begin);
    const Eigen::MatrixXd q = query.middleRows(begin, rows).cast<double>();
    const Eigen::MatrixXd d2 = (-2.0 * q * p.transpose()).rowwise() + p_norm;
    for (Eigen::Index i = 0; i < rows; ++i) {
      Eigen::Index best;
      d2.row(i).minCoeff(&best);
      out[begin + i] = (p.row(best) - q.row(i)).norm();
    }
  }
  return out;
}

float HeightOf(const Vertices& v) { return v.col(1).maxCoeff() - v.col(1).minCoeff(); }

Eigen::Vector3f ExtentsOf(const Vertices& v) {
  return (v.colwise().maxCoeff() - v.colwise().minCoeff()).transpose();
}

// Angle in degrees of the rotation that best aligns `from` with `to` (same
// vertices, centred; Kabsch): how far a posed frame is turned away from the rest
// mesh as a whole, whatever its limbs do.
double TurnDegrees(const Vertices& from, const Vertices& to) {
  const Eigen::MatrixXd a = from.cast<double>().rowwise() - from.cast<double>().colwise().mean();
  const Eigen::MatrixXd b = to.cast<double>().rowwise() - to.cast<double>().colwise().mean();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(a.transpose() * b,
                                              Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  const Eigen::Matrix3d r = svd.matrixV() * d * svd.matrixU().transpose();
  return std::acos(std::clamp((r.trace() - 1) / 2, -1.0, 1.0)) * 180 / M_PI;
}

// The rest mesh and the clip frames are in one frame: the skeleton's rest pose
// skins the rest mesh onto itself, and the first frame of some clip is turned
// by less than `max_turn_degrees` from the rest mesh (clips start near the rest
// orientation; a few start lying or turned, hence "some clip"). Returns the
// smallest turn over the clips (0 without clips).
double ExpectRestInClipFrame(const Character& c, const std::string& file, double max_turn_degrees) {
  const float size = ExtentsOf(c.rest.vertices).norm();
  const Vertices rest = SkinVertices(c, WorldTransforms(c.skeleton, c.skeleton.rest_local));
  EXPECT_LT((rest - c.rest.vertices).cwiseAbs().maxCoeff(), 1e-5f * size) << file;
  double best = c.clips.empty() ? 0 : 180;
  for (int k = 0; k < static_cast<int>(c.clips.size()); ++k) {
    best = std::min(best, TurnDegrees(c.rest.vertices, PoseAtTime(c, k, c.clips[k].start_s)));
  }
  EXPECT_LT(best, max_turn_degrees) << file << ": no clip starts near the rest orientation";
  return best;
}

fs::path AssetsDir() { return *testing::SharedDir() / "assets"; }
fs::path EvalDir() { return *testing::SharedDir() / "eval" / "dev"; }

// Loading is the slow part of these tests; each file is loaded once.
const Character& Loaded(const fs::path& path, const CharacterLoadOptions& options = {}) {
  static std::mutex mu;
  static std::map<std::string, std::unique_ptr<Character>> cache;
  std::lock_guard<std::mutex> lock(mu);
  auto& slot = cache[path.string() + (options.held_prop_bones.empty() ? "" : "+props")];
  if (!slot) {
    absl::StatusOr<Character> loaded = LoadCharacter(path, options);
    EXPECT_TRUE(loaded.ok()) << loaded.status();
    slot = std::make_unique<Character>(loaded.ok() ? *std::move(loaded) : Character{});
  }
  return *slot;
}

// Eval names ("kaykit/Knight") ↔ asset files ("kaykit-adventurers/Knight.glb").
const std::map<std::string, std::vector<std::string>>& FamilyFolders() {
  static const auto* folders = new std::map<std::string, std::vector<std::string>>{
      {"misc", {"assimp-rigged-misc"}},
      {"gltf", {"gltf-samples"}},
      {"kaykit", {"kaykit-adventurers"}},
      {"kenney", {"kenney-mini-characters"}},
      {"minetest", {"minetest-character"}},
      {"ogre", {"ogre-ninja"}},
      {"quaternius", {"quaternius-animals", "quaternius-creatures"}},
      {"zeroad", {"zeroad-units"}},
  };
  return *folders;
}

std::optional<fs::path> AssetForEvalName(const std::string& eval_name) {
  const size_t slash = eval_name.find('/');
  const auto it = FamilyFolders().find(eval_name.substr(0, slash));
  if (it == FamilyFolders().end()) return std::nullopt;
  for (const std::string& folder : it->second) {
    const fs::path p = AssetsDir() / folder / (eval_name.substr(slash + 1) + ".glb");
    if (fs::exists(p)) return p;
  }
  return std::nullopt;
}

// The reference rest OBJ of an asset file, if the eval set has one.
std::optional<fs::path> ReferenceRestFor(const std::string& asset) {
  const std::string folder = asset.substr(0, asset.find('/'));
  for (const auto& [family, folders] : FamilyFolders()) {
    if (std::find(folders.begin(), folders.end(), folder) == folders.end()) continue;
    const fs::path p =
        EvalDir() / "meshes" / (family + "__" + fs::path(asset).stem().string() + ".obj");
    if (fs::exists(p)) return p;
  }
  return std::nullopt;
}

// --- Posing primitives on a hand-built two-joint character -------------------

// Joint 0 (root) at the origin under a static ancestor offset of +1 in X;
// joint 1 one unit up. Vertex 0 on joint 0, vertex 1 on joint 1, vertex 2 at
// vertex 1's position bound half to each joint.
Character TwoJointCharacter() {
  Character c;
  Skeleton& s = c.skeleton;
  s.joint_names = {"root", "tip"};
  s.parents = {-1, 0};
  Eigen::Affine3f offset = Eigen::Affine3f::Identity();
  offset.translate(Eigen::Vector3f(1, 0, 0));
  s.root_offset = {offset, Eigen::Affine3f::Identity()};
  s.node_translation = {Eigen::Vector3f::Zero(), Eigen::Vector3f(0, 1, 0)};
  s.node_rotation = {Eigen::Quaternionf::Identity(), Eigen::Quaternionf::Identity()};
  s.node_scale = {Eigen::Vector3f::Ones(), Eigen::Vector3f::Ones()};
  Eigen::Affine3f tip = Eigen::Affine3f::Identity();
  tip.translate(Eigen::Vector3f(0, 1, 0));
  s.rest_local = {offset, tip};
  const Eigen::Affine3f tip_world = offset * tip;
  s.inverse_bind = {offset.inverse(), tip_world.inverse()};
  c.rest.vertices.resize(3, 3);
  c.rest.vertices << 1, 0, 0, 1, 2, 0, 1, 2, 0;
  c.rest.faces.resize(1, 3);
  c.rest.faces << 0, 1, 2;
  c.weights.resize(3, 2);
  c.weights << 1, 0, 0, 1, 0.5, 0.5;
  AnimationClip clip;
  clip.name = "bend";
  clip.start_s = 1;
  clip.duration_s = 3;
  clip.tracks.resize(2);
  // The tip turns from 0 to 90 degrees about Z between t = 1 s and t = 3 s and
  // its translation is not animated (falls back to the node's (0, 1, 0)).
  clip.tracks[1].rotation_times = {1, 3};
  clip.tracks[1].rotations = {
      Eigen::Quaternionf::Identity(),
      Eigen::Quaternionf(Eigen::AngleAxisf(M_PI / 2, Eigen::Vector3f::UnitZ()))};
  // The root moves from x = 0 to x = 2 (before the ancestor offset).
  clip.tracks[0].translation_times = {1, 3};
  clip.tracks[0].translations = {Eigen::Vector3f::Zero(), Eigen::Vector3f(2, 0, 0)};
  c.clips.push_back(clip);
  return c;
}

TEST(CharacterPosingTest, SampleClipLocalInterpolatesAndFallsBackToNodeTransform) {
  const Character c = TwoJointCharacter();
  const std::vector<Eigen::Affine3f> mid = SampleClipLocal(c, 0, 2.0);
  // Root: ancestor offset (+1) · lerp halfway (+1).
  EXPECT_TRUE(mid[0].translation().isApprox(Eigen::Vector3f(2, 0, 0), 1e-6f));
  // Tip: slerp halfway = 45 degrees, translation from the node transform.
  const Eigen::AngleAxisf angle(mid[1].rotation());
  EXPECT_NEAR(angle.angle(), M_PI / 4, 1e-5);
  EXPECT_NEAR(std::abs(angle.axis().z()), 1.0, 1e-5);
  EXPECT_TRUE(mid[1].translation().isApprox(Eigen::Vector3f(0, 1, 0), 1e-6f));
  // Times outside the keys clamp to the first and last key.
  EXPECT_TRUE(SampleClipLocal(c, 0, -5.0)[0].isApprox(SampleClipLocal(c, 0, 1.0)[0], 1e-6f));
  EXPECT_TRUE(SampleClipLocal(c, 0, 99.0)[1].isApprox(SampleClipLocal(c, 0, 3.0)[1], 1e-6f));
}

TEST(CharacterPosingTest, WorldTransformsAndSkinningFollowTheChain) {
  const Character c = TwoJointCharacter();
  // Rest: FK of rest_local reproduces the rest mesh exactly.
  const Vertices rest = SkinVertices(c, WorldTransforms(c.skeleton, c.skeleton.rest_local));
  EXPECT_TRUE(rest.isApprox(c.rest.vertices, 1e-6f));
  // End of the clip: root at x = 1 + 2, tip turned 90 degrees about Z, so the
  // tip vertex (one unit above the tip joint) points along -X.
  const std::vector<Eigen::Affine3f> world = WorldTransforms(c.skeleton, SampleClipLocal(c, 0, 3));
  EXPECT_TRUE(world[1].translation().isApprox(Eigen::Vector3f(3, 1, 0), 1e-6f));
  const Vertices posed = PoseAtTime(c, 0, 3);
  EXPECT_TRUE(posed.row(0).isApprox(Eigen::RowVector3f(3, 0, 0), 1e-5f)) << posed;
  EXPECT_TRUE(posed.row(1).isApprox(Eigen::RowVector3f(2, 1, 0), 1e-5f)) << posed;
  // Halfway vertex: the mean of what each joint alone does to it.
  EXPECT_TRUE(posed.row(2).isApprox(Eigen::RowVector3f(2.5f, 1.5f, 0), 1e-5f)) << posed;
  EXPECT_TRUE(posed.isApprox(SkinVerticesNaive(c, world), 1e-6f));
  EXPECT_EQ(FindClip(c, "bend"), 0);
  EXPECT_EQ(FindClip(c, "walk"), -1);
}

// --- Errors -------------------------------------------------------------------

TEST(LoadCharacterTest, MissingFileIsNotFound) {
  const absl::StatusOr<Character> c = LoadCharacter("/nonexistent/dir/hero.glb");
  EXPECT_EQ(c.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(c.status().message().find("hero.glb"), std::string::npos);
}

TEST(LoadCharacterTest, FromMemoryMatchesTheFileLoader) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path path = *::rigless::testing::SharedDir() / "assets/gltf-samples/Fox.glb";
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const absl::StatusOr<Character> from_file = LoadCharacter(path);
  const absl::StatusOr<Character> from_memory = LoadCharacterFromMemory(bytes, "GLB", "Fox");
  ASSERT_TRUE(from_file.ok()) << from_file.status();
  ASSERT_TRUE(from_memory.ok()) << from_memory.status();
  EXPECT_EQ(from_memory->name, "Fox");
  EXPECT_EQ(from_memory->rest.vertices, from_file->rest.vertices);
  EXPECT_EQ(from_memory->rest.faces, from_file->rest.faces);
  EXPECT_EQ(from_memory->weights, from_file->weights);
  EXPECT_EQ(from_memory->skeleton.joint_names, from_file->skeleton.joint_names);
  EXPECT_EQ(from_memory->clips.size(), from_file->clips.size());

  EXPECT_EQ(LoadCharacterFromMemory("", "glb", "empty").status().code(),
            absl::StatusCode::kInvalidArgument);
  const absl::StatusOr<Character> garbage =
      LoadCharacterFromMemory("this is not a glTF file", ".glb", "garbage");
  EXPECT_EQ(garbage.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(garbage.status().message().find("garbage"), std::string::npos) << garbage.status();
}

// A file of fuzz/regressions/character/ without its first byte (the fuzz target's format
// selector): the character file itself.
std::string CharacterRegression(const std::string& name) {
  const fs::path path = ::rigless::testing::RepoDir() / "fuzz/regressions/character" / name;
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_GT(bytes.size(), 1u) << path;
  return bytes.size() > 1 ? bytes.substr(1) : std::string();
}

// Found by fuzz/character_fuzzer: keys out of time order used to load, breaking
// Interpolate's binary search and the clip's range (JointTrack promises ascending times).
TEST(LoadCharacterTest, KeyTimesOutOfOrderAreInvalidArgument) {
  const absl::StatusOr<Character> c = LoadCharacterFromMemory(
      CharacterRegression("descending-key-times.gltf"), "gltf", "descending");
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument) << c.status();
  EXPECT_NE(c.status().message().find("ascending"), std::string::npos) << c.status();

  // The same file with its key times in order loads, with the clip.
  const absl::StatusOr<Character> loaded =
      LoadCharacterFromMemory(CharacterRegression("basic-skinned-triangle.gltf"), "gltf", "basic");
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->clips.size(), 1u);
}

// Found by fuzz/character_fuzzer: assimp allocated a GLB chunk's declared length (4 GB for a
// 213 kB file) before comparing it with the file. The container is checked first.
TEST(LoadCharacterTest, GlbChunksPastTheFileAreRefusedBeforeAssimpReadsThem) {
  const std::string glb = CharacterRegression("glb-chunk-length-past-the-file");
  const absl::Status status = LoadCharacterFromMemory(glb, "glb", "chunk").status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find("chunk 0 at byte 12 says 4294913820 bytes, past the end"),
            std::string::npos)
      << status;
  // The same bytes under another extension: assimp would sniff the content, so the check
  // does not depend on the name.
  EXPECT_EQ(LoadCharacterFromMemory(glb, "fbx", "chunk").status().code(),
            absl::StatusCode::kInvalidArgument);
  // A header longer than the file.
  std::string truncated = glb.substr(0, 40);
  EXPECT_NE(LoadCharacterFromMemory(truncated, "glb", "cut").status().message().find("header says"),
            std::string::npos);
}

// Found by fuzz/character_fuzzer (an out-of-memory, not an error): nodes instancing one mesh
// multiply its vertices, so a small file can describe a scene far larger than it stores. The
// loader sizes the scene (instances counted) before allocating and refuses past
// CharacterLoadOptions' limits, naming them. (A file with many instances is not used here:
// assimp 5.2 leaks the copies it makes of instanced meshes, which LeakSanitizer reports.)
TEST(LoadCharacterTest, ScenesPastTheSizeLimitsAreRefusedNamingTheLimit) {
  const std::string triangle = CharacterRegression("basic-skinned-triangle.gltf");
  ASSERT_TRUE(LoadCharacterFromMemory(triangle, "gltf", "triangle").ok());

  CharacterLoadOptions options;
  options.limits.max_vertices = 2;
  absl::Status status = LoadCharacterFromMemory(triangle, "gltf", "triangle", options).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
  EXPECT_NE(status.message().find("3 vertices (instances counted), above the limit of 2"),
            std::string::npos)
      << status;

  options = {};
  options.limits.max_faces = 0;
  status = LoadCharacterFromMemory(triangle, "gltf", "triangle", options).status();
  EXPECT_NE(status.message().find("1 faces (instances counted), above the limit of 0"),
            std::string::npos)
      << status;

  options = {};
  options.max_joints = 1;
  status = LoadCharacterFromMemory(triangle, "gltf", "triangle", options).status();
  EXPECT_NE(status.message().find("2 joints, above the limit of 1"), std::string::npos) << status;

  options = {};
  options.max_weight_entries = 5;  // 3 vertices x 2 joints
  status = LoadCharacterFromMemory(triangle, "gltf", "triangle", options).status();
  EXPECT_NE(status.message().find("= 6 skinning weights, above the limit of 5"), std::string::npos)
      << status;
}

// Stylised humanoids are often exported with repeated bone names (Quaternius-style exports);
// glTF refers to nodes by index, so they load: names are labels, nodes the identity. The
// files are made here from small glTFs by giving joints one name.
TEST(LoadCharacterTest, RepeatedBoneNamesInGltfLoadAsDistinctJoints) {
  // The repository's two-joint triangle (root -> tip, a clip rotating tip), with both
  // joints named "root".
  nlohmann::json doc = nlohmann::json::parse(CharacterRegression("basic-skinned-triangle.gltf"));
  const absl::StatusOr<Character> unique = LoadCharacterFromMemory(doc.dump(), "gltf", "basic");
  ASSERT_TRUE(unique.ok()) << unique.status();
  doc["nodes"][2]["name"] = "root";
  const std::string repeated = doc.dump();
  {
    const absl::StatusOr<Character> c = LoadCharacterFromMemory(repeated, "gltf", "repeated");
    ASSERT_TRUE(c.ok()) << c.status();
    EXPECT_EQ(c->skeleton.joint_names, (std::vector<std::string>{"root", "root#2"}));
    EXPECT_EQ(c->skeleton.parents, unique->skeleton.parents);
    ASSERT_EQ(c->clips.size(), 1u);
    // The clip's channel targets the second "root" (the former tip), not the first.
    EXPECT_TRUE(c->clips[0].tracks[0].rotations.empty());
    EXPECT_FALSE(c->clips[0].tracks[1].rotations.empty());
    EXPECT_TRUE(PoseAtTime(*c, 0, 0.75).isApprox(PoseAtTime(*unique, 0, 0.75)));
  }
}

TEST(LoadCharacterTest, RepeatedBoneNamesInSharedAssetsPoseLikeTheOriginals) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path dir = fs::path(::testing::TempDir()) / "character_test_repeated";
  fs::create_directories(dir);
  // SimpleSkin.gltf (a .gltf: read from the file, its buffers embedded): every joint "Bone".
  const fs::path simple = *::rigless::testing::SharedDir() / "assets/gltf-samples/SimpleSkin.gltf";
  std::ifstream simple_in(simple);
  nlohmann::json doc = nlohmann::json::parse(simple_in);
  for (int joint : doc["skins"][0]["joints"]) doc["nodes"][joint]["name"] = "Bone";
  const fs::path simple_out = dir / "SimpleSkinBones.gltf";
  std::ofstream(simple_out) << doc.dump();
  // Fox.glb (a .glb: the JSON chunk rewritten in its container): every joint "Bone".
  const fs::path fox = *::rigless::testing::SharedDir() / "assets/gltf-samples/Fox.glb";
  std::ifstream fox_in(fox, std::ios::binary);
  const std::string glb((std::istreambuf_iterator<char>(fox_in)), std::istreambuf_iterator<char>());
  ASSERT_GT(glb.size(), 20u);
  uint32_t json_length = 0;
  std::memcpy(&json_length, glb.data() + 12, 4);
  nlohmann::json fox_doc = nlohmann::json::parse(glb.substr(20, json_length));
  for (int joint : fox_doc["skins"][0]["joints"]) fox_doc["nodes"][joint]["name"] = "Bone";
  std::string json = fox_doc.dump();
  json.append((4 - json.size() % 4) % 4, ' ');
  std::string out = glb.substr(0, 20) + json + glb.substr(20 + json_length);
  const uint32_t total = static_cast<uint32_t>(out.size()),
                 length = static_cast<uint32_t>(json.size());
  std::memcpy(out.data() + 8, &total, 4);
  std::memcpy(out.data() + 12, &length, 4);
  const fs::path fox_out = dir / "FoxBones.glb";
  std::ofstream(fox_out, std::ios::binary) << out;

  for (const auto& [original, repeated] :
       {std::pair{simple, simple_out}, std::pair{fox, fox_out}}) {
    const absl::StatusOr<Character> a = LoadCharacter(original);
    const absl::StatusOr<Character> b = LoadCharacter(repeated);
    ASSERT_TRUE(a.ok()) << a.status();
    ASSERT_TRUE(b.ok()) << repeated << ": " << b.status();
    ASSERT_EQ(b->skeleton.num_joints(), a->skeleton.num_joints()) << repeated;
    EXPECT_EQ(b->skeleton.parents, a->skeleton.parents) << repeated;
    const std::vector<std::string>& names = b->skeleton.joint_names;
    EXPECT_EQ(std::count(names.begin(), names.end(), "Bone"), 1) << repeated;
    for (const std::string& name : names) EXPECT_EQ(name.rfind("Bone", 0), 0u) << name;
    EXPECT_EQ(std::set<std::string>(names.begin(), names.end()).size(), names.size())
        << "joint names are unique";
    EXPECT_EQ(b->rest.vertices, a->rest.vertices) << repeated;
    ASSERT_EQ(b->clips.size(), a->clips.size());
    for (size_t clip = 0; clip < a->clips.size(); ++clip) {
      const double t = 0.37 * a->clips[clip].duration_s + a->clips[clip].start_s;
      EXPECT_TRUE(PoseAtTime(*b, static_cast<int>(clip), t)
                      .isApprox(PoseAtTime(*a, static_cast<int>(clip), t), 1e-5f))
          << repeated << " clip " << clip;
    }
  }
}

// Found by fuzz/character_fuzzer: assimp's BVH reader leaked its nodes when it threw on a bad
// channel (and has a known use-after-free). Only the readers of the documented character
// formats are enabled now, so BVH and static-mesh formats are refused unparsed, with the
// supported formats in the message.
TEST(LoadCharacterTest, FormatsOutsideTheCharacterFormatsAreRefusedUnparsed) {
  const std::string bvh = CharacterRegression("bvh-bad-channel");
  for (const char* hint : {"bvh", ""}) {
    const absl::StatusOr<Character> c = LoadCharacterFromMemory(bvh, hint, "walk");
    EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument) << hint;
    EXPECT_NE(c.status().message().find("character formats: .glb"), std::string::npos)
        << c.status();
  }
  // OBJ has a reader in assimp but no skin: refused as a format, not as "no skinned mesh".
  const absl::StatusOr<Character> obj =
      LoadCharacterFromMemory("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "obj", "triangle");
  EXPECT_EQ(obj.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(obj.status().message().find("character formats"), std::string::npos) << obj.status();
}

// Found by fuzz/character_fuzzer: a mesh whose triangles all collapse when coincident
// vertices are merged loaded with no faces (character.h promises at least one).
TEST(LoadCharacterTest, AllTrianglesDegenerateIsInvalidArgument) {
  const absl::StatusOr<Character> c =
      LoadCharacterFromMemory(CharacterRegression("all-triangles-degenerate"), "gltf", "collapsed");
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument) << c.status();
  EXPECT_NE(c.status().message().find("all 1 triangles are degenerate"), std::string::npos)
      << c.status();
}

TEST(LoadCharacterTest, UnreadableAndUnskinnedFilesAreInvalidArgument) {
  const fs::path dir = fs::path(::testing::TempDir()) / "character_test";
  fs::create_directories(dir);
  const fs::path garbage = dir / "garbage.glb";
  std::ofstream(garbage) << "this is not a glTF file";
  const absl::StatusOr<Character> bad = LoadCharacter(garbage);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("garbage.glb"), std::string::npos);

  // A glTF triangle without a skin.
  const fs::path triangle = dir / "static.gltf";
  std::ofstream(triangle)
      << R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)"
      << R"("meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],"accessors":[{)"
      << R"("bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],)"
      << R"("max":[1,1,0]}],"bufferViews":[{"buffer":0,"byteLength":36}],"buffers":[{)"
      << R"("byteLength":36,"uri":"data:application/octet-stream;base64,)"
      << R"(AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}]})";
  const absl::StatusOr<Character> unskinned = LoadCharacter(triangle);
  EXPECT_EQ(unskinned.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(unskinned.status().message().find("no skinned mesh"), std::string::npos)
      << unskinned.status();
}

// --- Every shared asset ---------------------------------------------------------

struct AssetCase {
  const char* file;  // under ../shared/assets
  int skin_joints;   // from the assets README
  int clips;
  float height;  // Y extent of the rest mesh, 3 significant digits
};

// All .glb/.gltf files of ../shared/assets/README.md.
const AssetCase kAssets[] = {
    {"assimp-rigged-misc/BCN_Epileptic.glb", 57, 1, 1.81f},
    {"assimp-rigged-misc/Testwuson.glb", 39, 2, 1.52f},
    {"assimp-rigged-misc/mrfixit.glb", 75, 1, 7.9f},
    {"gltf-samples/CesiumMan.glb", 19, 1, 1.51f},
    {"gltf-samples/Fox.glb", 24, 3, 79.0f},
    {"gltf-samples/SimpleSkin.gltf", 2, 1, 2.0f},
    {"kaykit-adventurers/Knight.glb", 41, 76, 2.47f},
    {"kaykit-adventurers/Mage.glb", 41, 76, 2.72f},
    {"kaykit-adventurers/Rogue.glb", 41, 76, 2.19f},
    {"kenney-mini-characters/character-female-a.glb", 7, 32, 0.776f},
    {"kenney-mini-characters/character-female-b.glb", 7, 32, 0.723f},
    {"kenney-mini-characters/character-female-c.glb", 7, 32, 0.776f},
    {"kenney-mini-characters/character-female-d.glb", 7, 32, 0.776f},
    {"kenney-mini-characters/character-female-e.glb", 7, 32, 0.716f},
    {"kenney-mini-characters/character-female-f.glb", 7, 32, 0.671f},
    {"kenney-mini-characters/character-male-a.glb", 7, 32, 0.671f},
    {"kenney-mini-characters/character-male-b.glb", 7, 32, 0.661f},
    {"kenney-mini-characters/character-male-c.glb", 7, 32, 0.793f},
    {"kenney-mini-characters/character-male-d.glb", 7, 32, 0.722f},
    {"kenney-mini-characters/character-male-e.glb", 7, 32, 0.676f},
    {"kenney-mini-characters/character-male-f.glb", 7, 32, 0.671f},
    {"minetest-character/character.glb", 7, 6, 17.0f},
    {"ogre-ninja/ninja.glb", 28, 20, 192.0f},
    {"quaternius-animals/Alpaca.glb", 46, 13, 5.4f},
    {"quaternius-animals/Deer.glb", 46, 13, 4.27f},
    {"quaternius-animals/Donkey.glb", 50, 13, 3.95f},
    {"quaternius-animals/Fox.glb", 51, 12, 2.68f},
    {"quaternius-animals/Horse.glb", 50, 13, 4.82f},
    {"quaternius-animals/Horse_White.glb", 50, 13, 4.82f},
    {"quaternius-animals/Husky.glb", 49, 12, 3.19f},
    {"quaternius-animals/ShibaInu.glb", 46, 12, 3.1f},
    {"quaternius-animals/Stag.glb", 38, 13, 5.38f},
    {"quaternius-creatures/Blobfish.glb", 6, 6, 2.35f},
    {"quaternius-creatures/Frog.glb", 28, 4, 1.5f},
    {"quaternius-creatures/Koi.glb", 6, 6, 4.48f},
    {"quaternius-creatures/Rat.glb", 31, 6, 2.29f},
    {"quaternius-creatures/Shark.glb", 6, 6, 3.79f},
    {"quaternius-creatures/Snake.glb", 15, 4, 3.04f},
    {"quaternius-creatures/Snake_angry.glb", 15, 4, 3.05f},
    {"quaternius-creatures/Spider.glb", 39, 5, 1.95f},
    {"quaternius-creatures/Swordfish.glb", 6, 6, 3.82f},
    {"quaternius-creatures/Wasp.glb", 29, 3, 3.99f},
    {"zeroad-units/auroch_a.glb", 35, 6, 4.72f},
    {"zeroad-units/biped_clip_library.glb", 46, 44, 3.85f},
    {"zeroad-units/bull_a.glb", 35, 6, 3.49f},
    {"zeroad-units/bull_b.glb", 35, 6, 3.49f},
    {"zeroad-units/cattle_female_a.glb", 35, 6, 3.37f},
    {"zeroad-units/cattle_female_b.glb", 35, 6, 3.37f},
    {"zeroad-units/cattle_male_a.glb", 35, 6, 3.37f},
    {"zeroad-units/elephant_asian_male.glb", 58, 1, 8.25f},
    {"zeroad-units/f_armor_dress.glb", 46, 12, 3.86f},
    {"zeroad-units/f_dress.glb", 46, 12, 3.86f},
    {"zeroad-units/f_tunic_short.glb", 46, 12, 3.86f},
    {"zeroad-units/fox.glb", 40, 2, 1.48f},
    {"zeroad-units/giraffe_adult.glb", 31, 2, 12.8f},
    {"zeroad-units/giraffe_infant.glb", 31, 2, 7.7f},
    {"zeroad-units/horse.glb", 49, 6, 5.56f},
    {"zeroad-units/horse_barb.glb", 49, 6, 5.56f},
    {"zeroad-units/horse_celtic.glb", 49, 6, 5.52f},
    {"zeroad-units/horse_lusitano.glb", 49, 6, 5.56f},
    {"zeroad-units/horse_marwari.glb", 49, 6, 5.62f},
    {"zeroad-units/horse_persian.glb", 49, 6, 5.56f},
    {"zeroad-units/horse_tessalian.glb", 49, 6, 5.56f},
    {"zeroad-units/m_armor_dress_sleeves.glb", 46, 12, 3.85f},
    {"zeroad-units/m_armor_hero_tunic.glb", 46, 12, 3.86f},
    {"zeroad-units/m_armor_pants.glb", 46, 12, 3.85f},
    {"zeroad-units/m_armor_pants_tunic_short.glb", 46, 12, 3.85f},
    {"zeroad-units/m_armor_tunic_long_med_sleeves.glb", 46, 12, 3.85f},
    {"zeroad-units/m_armor_tunic_long_sleeves.glb", 46, 12, 3.85f},
    {"zeroad-units/m_armor_tunic_short_med_sleeves.glb", 46, 12, 3.85f},
    {"zeroad-units/m_armor_tunic_short_sleeves.glb", 46, 12, 3.85f},
    {"zeroad-units/m_dress_sleeves.glb", 46, 12, 3.85f},
    {"zeroad-units/m_hero_pants_tunic.glb", 46, 12, 3.86f},
    {"zeroad-units/m_naked.glb", 46, 12, 3.85f},
    {"zeroad-units/m_pants_loose_01.glb", 46, 12, 3.85f},
    {"zeroad-units/m_pants_tunic_long.glb", 46, 12, 3.85f},
    {"zeroad-units/m_robe.glb", 46, 12, 3.85f},
    {"zeroad-units/m_tunic_short.glb", 46, 12, 3.85f},
    {"zeroad-units/wildebeest_adult.glb", 35, 6, 4.06f},
    {"zeroad-units/wolf.glb", 32, 2, 2.29f},
    {"zeroad-units/zebu.glb", 35, 6, 3.73f},
};

class AssetTest : public ::testing::TestWithParam<AssetCase> {};

// Largest turn, in degrees, allowed between the rest mesh and the first frame of
// the clip that starts closest to it (ExpectRestInClipFrame). A rest mesh in a
// different frame from its clips is turned by 90 degrees or mirrored.
constexpr double kMaxStartTurn = 30;

TEST_P(AssetTest, LoadsInBindPoseWithNormalisedWeights) {
  RIGLESS_REQUIRE_SHARED();
  const AssetCase& a = GetParam();
  const Character& c = Loaded(AssetsDir() / a.file);
  ASSERT_GT(c.rest.num_vertices(), 0);
  const int n = c.rest.num_vertices(), j = c.skeleton.num_joints();
  EXPECT_EQ(j, a.skin_joints);
  EXPECT_EQ(static_cast<int>(c.clips.size()), a.clips);
  const float h = HeightOf(c.rest.vertices);
  if (c.report.unweighted_vertices == 0) {
    EXPECT_NEAR(h, a.height, 0.01f * a.height);
  } else {
    // Wasp.glb has 6 vertices without weights; the README's height has them at
    // the origin (what glTF's skinning formula gives), we keep them in place.
    EXPECT_LE(h, a.height);
  }
  ASSERT_EQ(c.weights.rows(), n);
  ASSERT_EQ(c.weights.cols(), j);
  EXPECT_GE(c.weights.minCoeff(), 0.0f);
  EXPECT_LT((c.weights.rowwise().sum().array() - 1).abs().maxCoeff(), 1e-5f);
  ASSERT_GT(c.rest.num_faces(), 0);
  EXPECT_GE(c.rest.faces.minCoeff(), 0);
  EXPECT_LT(c.rest.faces.maxCoeff(), n);
  for (int p = 0; p < j; ++p) EXPECT_LT(c.skeleton.parents[p], p);
  // The skeleton's rest pose skins the rest mesh onto itself.
  const Vertices rest = SkinVertices(c, WorldTransforms(c.skeleton, c.skeleton.rest_local));
  EXPECT_LT((rest - c.rest.vertices).cwiseAbs().maxCoeff(), 1e-5f * h);
  // The blocked skinning equals the per-vertex reference on a clip frame.
  if (!c.clips.empty()) {
    const AnimationClip& clip = c.clips[0];
    const auto world =
        WorldTransforms(c.skeleton, SampleClipLocal(c, 0, 0.5 * (clip.start_s + clip.duration_s)));
    EXPECT_LT((SkinVertices(c, world) - SkinVerticesNaive(c, world)).cwiseAbs().maxCoeff(),
              1e-5f * h);
  }
}

// Every vertex of the reference rest OBJ lies on our rest mesh.
TEST_P(AssetTest, RestMeshCoversReferenceMesh) {
  RIGLESS_REQUIRE_SHARED();
  const AssetCase& a = GetParam();
  const std::optional<fs::path> reference = ReferenceRestFor(a.file);
  if (!reference) GTEST_SKIP() << "no reference rest mesh in eval/dev for " << a.file;
  const absl::StatusOr<Mesh> ref = ReadMesh(*reference);
  ASSERT_TRUE(ref.ok()) << ref.status();
  const Character& c = Loaded(AssetsDir() / a.file);
  const float h = HeightOf(ref->vertices);
  const double worst = NearestDistances(ref->vertices, c.rest.vertices).maxCoeff() / h;
  const Eigen::VectorXd back = NearestDistances(c.rest.vertices, ref->vertices) / h;
  const int extra = static_cast<int>((back.array() > 1e-3).count());
  std::printf("[ reference ] %-48s ours %5d ref %5d  worst %.2e h  extra %d\n", a.file,
              c.rest.num_vertices(), ref->num_vertices(), worst, extra);
  EXPECT_LE(worst, 1e-3);
  // Extra vertices are held props the loader cannot recognise (see
  // CharacterLoadOptions::held_prop_bones): only the OGRE ninja's sword.
  EXPECT_EQ(extra, std::string(a.file) == "ogre-ninja/ninja.glb" ? 58 : 0);
}

// Frames are continuous in time and the character stays upright. Game clips
// are fast (a Kenney melee swing moves the arm 0.47 h in 1/60 s, the Minetest
// character turns its whole body), so the 1/60 s step is reported, and
// continuity is asserted over 0.5 ms: no vertex moves more than 0.05 h (a speed
// of 100 heights per second), which a jump in the keys (a flipped quaternion, a
// wrong time unit) at a sampled time would exceed.
TEST_P(AssetTest, ClipsAreContinuousAndUpright) {
  RIGLESS_REQUIRE_SHARED();
  const AssetCase& a = GetParam();
  const Character& c = Loaded(AssetsDir() / a.file);
  const float h = HeightOf(c.rest.vertices);
  double worst_step = 0, worst_fine = 0, min_extent = 1e30, max_extent = 0;
  for (int k = 0; k < static_cast<int>(c.clips.size()); ++k) {
    const AnimationClip& clip = c.clips[k];
    for (int s = 0; s <= 10; ++s) {
      const double t = clip.start_s + (clip.duration_s - clip.start_s) * s / 10.0;
      const Vertices now = PoseAtTime(c, k, t);
      const double step = (PoseAtTime(c, k, t + 1.0 / 60) - now).rowwise().norm().maxCoeff() / h;
      const double fine = (PoseAtTime(c, k, t + 0.0005) - now).rowwise().norm().maxCoeff() / h;
      worst_step = std::max(worst_step, step);
      worst_fine = std::max(worst_fine, fine);
      min_extent = std::min<double>(min_extent, HeightOf(now) / h);
      max_extent = std::max<double>(max_extent, HeightOf(now) / h);
    }
  }
  std::printf("[ clips     ] %-48s 1/60 s step %.3f h  0.5 ms step %.4f h  Y %.2f..%.2f h\n",
              a.file, worst_step, worst_fine, min_extent, max_extent);
  EXPECT_LT(worst_fine, 0.05);
  // Upright: lying-down clips (deaths) keep more than a tenth of the height,
  // none stretches the character beyond 2.5 times it.
  EXPECT_GT(min_extent, 0.1);
  EXPECT_LT(max_extent, 2.5);
}

TEST_P(AssetTest, RestMeshIsInTheClipsFrame) {
  RIGLESS_REQUIRE_SHARED();
  const AssetCase& a = GetParam();
  const double turn = ExpectRestInClipFrame(Loaded(AssetsDir() / a.file), a.file, kMaxStartTurn);
  std::printf("[ frame     ] %-48s smallest clip-start turn %.1f deg\n", a.file, turn);
}

std::string AssetName(const ::testing::TestParamInfo<AssetCase>& info) {
  std::string name = info.param.file;
  for (char& ch : name) {
    if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
  }
  return name;
}

INSTANTIATE_TEST_SUITE_P(SharedAssets, AssetTest, ::testing::ValuesIn(kAssets), AssetName);

// Every reference rest mesh of the eval set belongs to one of the assets above
// (bone-length variants "__v1" are derived meshes, not files).
TEST(CharacterReferenceTest, EveryReferenceRestMeshHasAnAsset) {
  RIGLESS_REQUIRE_SHARED();
  std::set<std::string> covered;
  for (const AssetCase& a : kAssets) {
    if (auto ref = ReferenceRestFor(a.file)) covered.insert(ref->filename().string());
  }
  int references = 0;
  for (const auto& entry : fs::directory_iterator(EvalDir() / "meshes")) {
    const std::string name = entry.path().filename().string();
    if (name.find("__v") != std::string::npos) continue;
    ++references;
    EXPECT_TRUE(covered.count(name)) << name << " has no asset in kAssets";
  }
  EXPECT_GT(references, 50);
}

// The anchor joint of the eval set's root-motion removal ("the rig's first
// branching or weighted joint"): from the first root, descend while a joint has
// no skin weight and a single child whose subtree is weighted (unweighted IK
// and control joints hanging under the root do not count as branches).
int AnchorJoint(const Character& c) {
  const Skeleton& s = c.skeleton;
  const int n = s.num_joints();
  std::vector<char> weighted(n, 0);
  for (int k = n - 1; k >= 0; --k) {  // children come after parents
    if (c.weights.col(k).maxCoeff() > 0) weighted[k] = 1;
    if (weighted[k] && s.parents[k] >= 0) weighted[s.parents[k]] = 1;
  }
  int j = 0;
  while (true) {
    std::vector<int> children;
    for (int k = 0; k < n; ++k) {
      if (s.parents[k] == j && weighted[k]) children.push_back(k);
    }
    if (children.size() != 1 || c.weights.col(j).maxCoeff() > 0) return j;
    j = children[0];
  }
}

// `clip` of `library` re-keyed onto `target`'s joints by name (joints the
// library lacks keep their node transforms): how 0 A.D. outfits play the clips
// of biped_clip_library.glb.
AnimationClip ClipByJointName(const Character& library, int clip, const Character& target) {
  AnimationClip out = library.clips[clip];
  out.tracks.assign(target.skeleton.num_joints(), JointTrack{});
  for (int j = 0; j < target.skeleton.num_joints(); ++j) {
    const int from = library.skeleton.FindJoint(target.skeleton.joint_names[j]);
    if (from >= 0) out.tracks[j] = library.clips[clip].tracks[from];
  }
  return out;
}

// Clip frames match the posed OBJs of the same-skeleton cases. The eval set
// removed root motion (the anchor joint is kept at its rest position), so our
// frame is translated to put the anchor joint back at its rest position too.
TEST(CharacterReferenceTest, ClipFramesMatchPosedReferences) {
  RIGLESS_REQUIRE_SHARED();
  std::ifstream manifest(EvalDir() / "manifest.jsonl");
  ASSERT_TRUE(manifest) << "cannot open " << (EvalDir() / "manifest.jsonl");
  std::set<std::string> seen;
  int frames = 0;
  double worst = 0;
  std::string worst_frame;
  for (std::string line; std::getline(manifest, line);) {
    const nlohmann::json item = nlohmann::json::parse(line);
    const nlohmann::json& meta = item["meta"];
    if (item["group"].get<std::string>().rfind("same-skeleton/", 0) != 0) continue;
    if (meta["pose"] != "clip") continue;
    for (const char* side : {"source", "target"}) {
      const std::string posed_path = item[std::string(side) + "_posed"];
      if (!seen.insert(posed_path).second) continue;
      const std::optional<fs::path> asset = AssetForEvalName(meta[side]);
      ASSERT_TRUE(asset) << "no asset for " << meta[side];
      Character c = Loaded(*asset);
      const std::string clip_name = meta["clip"];
      int clip = FindClip(c, clip_name);
      if (clip < 0 && asset->parent_path().filename() == "zeroad-units") {
        const Character& library = Loaded(asset->parent_path() / "biped_clip_library.glb");
        const int from = FindClip(library, clip_name);
        ASSERT_GE(from, 0) << "biped_clip_library.glb has no clip " << clip_name;
        c.clips.push_back(ClipByJointName(library, from, c));
        clip = static_cast<int>(c.clips.size()) - 1;
      }
      ASSERT_GE(clip, 0) << *asset << " has no clip " << clip_name;
      const absl::StatusOr<Mesh> ref = ReadMesh(EvalDir() / posed_path);
      ASSERT_TRUE(ref.ok()) << ref.status();
      const double t = meta["time"].get<double>();
      const auto world = WorldTransforms(c.skeleton, SampleClipLocal(c, clip, t));
      const int anchor = AnchorJoint(c);
      const Eigen::Vector3f shift =
          c.skeleton.inverse_bind[anchor].inverse().translation() - world[anchor].translation();
      const Vertices posed = SkinVertices(c, world).rowwise() + shift.transpose();
      const float h = HeightOf(c.rest.vertices);
      const double d = NearestDistances(ref->vertices, posed).maxCoeff() / h;
      if (d > worst) {
        worst = d;
        worst_frame = posed_path;
      }
      EXPECT_LT(d, 1e-3) << posed_path << " (clip " << meta["clip"] << ", t " << t << ")";
      ++frames;
    }
  }
  std::printf("[ posed     ] %d frames, worst %.2e h (%s)\n", frames, worst, worst_frame.c_str());
  EXPECT_GT(frames, 50);
}

// --- Other formats (Debian's assimp-testmodels) ----------------------------------

fs::path TestModels() { return "/usr/share/assimp/models"; }

// The .X originals of two shared assets (the README demo's source and target)
// load with their bone hierarchies (54 and 37 bones; the converted .glb files add
// the mesh frames as joints) and clips, as characters a user can pose.
TEST(OtherFormatsTest, DirectXOriginalsLoad) {
  struct Case {
    const char* file;
    int bones;
    int clips;
  };
  for (const Case& x : {Case{"X/BCN_Epileptic.X", 54, 1}, Case{"X/Testwuson.X", 37, 3}}) {
    if (!fs::exists(TestModels() / x.file)) {
      if (testing::RunningUnderCi()) FAIL() << "assimp-testmodels missing: " << x.file;
      GTEST_SKIP() << "Debian package assimp-testmodels not installed";
    }
    absl::StatusOr<Character> c = LoadCharacter(TestModels() / x.file);
    ASSERT_TRUE(c.ok()) << c.status();
    std::printf("[ x         ] %s: N %d, J %d, clips %zu, merged %d\n", x.file,
                c->rest.num_vertices(), c->skeleton.num_joints(), c->clips.size(),
                c->report.merged_vertices);
    EXPECT_EQ(c->skeleton.num_joints(), x.bones) << x.file;
    EXPECT_EQ(static_cast<int>(c->clips.size()), x.clips) << x.file;
    EXPECT_LT((c->weights.rowwise().sum().array() - 1).abs().maxCoeff(), 1e-5f);
    const Vertices rest = SkinVertices(*c, WorldTransforms(c->skeleton, c->skeleton.rest_local));
    const float size =
        (c->rest.vertices.colwise().maxCoeff() - c->rest.vertices.colwise().minCoeff()).norm();
    EXPECT_LT((rest - c->rest.vertices).cwiseAbs().maxCoeff(), 1e-5f * size);
    // The clip moves the mesh, continuously.
    const AnimationClip& clip = c->clips[0];
    const double mid = 0.5 * (clip.start_s + clip.duration_s);
    const Vertices a = PoseAtTime(*c, 0, mid), b = PoseAtTime(*c, 0, mid + 1.0 / 60);
    EXPECT_GT((a - c->rest.vertices).rowwise().norm().maxCoeff(), 1e-3f * size) << x.file;
    EXPECT_LT((b - a).rowwise().norm().maxCoeff(), 0.1f * size) << x.file;
  }
}

// The .X originals come out like their .glb conversions: rest mesh in the clips'
// frame, upright (+Y up) with the same extents per axis. D3DX ignores the
// transform of a skinned mesh's frame, which in both files turns Y up into Z up
// (and moves BCN's head mesh): the loader must too.
TEST(OtherFormatsTest, DirectXOriginalsAreUprightLikeTheirConversions) {
  RIGLESS_REQUIRE_SHARED();
  for (const char* name : {"BCN_Epileptic", "Testwuson"}) {
    const fs::path x = TestModels() / "X" / (std::string(name) + ".X");
    if (!fs::exists(x)) {
      if (testing::RunningUnderCi()) FAIL() << "assimp-testmodels missing: " << x;
      GTEST_SKIP() << "Debian package assimp-testmodels not installed";
    }
    const Character& c = Loaded(x);
    const Character& glb =
        Loaded(AssetsDir() / "assimp-rigged-misc" / (std::string(name) + ".glb"));
    ASSERT_GT(c.rest.num_vertices(), 0);
    ASSERT_GT(glb.rest.num_vertices(), 0);
    const double turn = ExpectRestInClipFrame(c, x.string(), kMaxStartTurn);
    const Eigen::Vector3f ours = ExtentsOf(c.rest.vertices), theirs = ExtentsOf(glb.rest.vertices);
    const float h = theirs.y();
    const double worst = NearestDistances(glb.rest.vertices, c.rest.vertices).maxCoeff() / h;
    std::printf(
        "[ x upright ] %s: extents %.4f %.4f %.4f, .glb %.4f %.4f %.4f; clip-start turn %.1f deg;"
        " .glb rest vertex to ours worst %.2e h\n",
        name, ours.x(), ours.y(), ours.z(), theirs.x(), theirs.y(), theirs.z(), turn, worst);
    if (std::string(name) == "BCN_Epileptic") {
      // A standing human: tallest along Y.
      EXPECT_GE(ours.y(), ours.maxCoeff()) << name;
    }
    // Per axis, which is stricter than comparing the sorted extents.
    for (int axis = 0; axis < 3; ++axis) {
      EXPECT_NEAR(ours[axis], theirs[axis], 0.02f * theirs[axis]) << name << " axis " << axis;
    }
    // And vertex by vertex: the conversion mirrored the left-handed file's Z,
    // as assimp does (1.7e-6 h measured).
    EXPECT_LT(worst, 1e-4) << name;
  }
}

TEST(OtherFormatsTest, FbxSkeletonsLoad) {
  for (const char* file : {"FBX/huesitos.fbx", "FBX/animation_with_skeleton.fbx"}) {
    if (!fs::exists(TestModels() / file)) {
      if (testing::RunningUnderCi()) FAIL() << "assimp-testmodels missing: " << file;
      GTEST_SKIP() << "Debian package assimp-testmodels not installed";
    }
    absl::StatusOr<Character> c = LoadCharacter(TestModels() / file);
    ASSERT_TRUE(c.ok()) << c.status();
    std::printf("[ fbx       ] %s: N %d, J %d, clips %zu\n", file, c->rest.num_vertices(),
                c->skeleton.num_joints(), c->clips.size());
    EXPECT_GT(c->rest.num_vertices(), 0);
    EXPECT_GT(c->skeleton.num_joints(), 1);
  }
}

// --- Options ------------------------------------------------------------------------

TEST(CharacterOptionsTest, HeldPropBonesDropTheNinjasSword) {
  RIGLESS_REQUIRE_SHARED();
  CharacterLoadOptions options;
  options.held_prop_bones = {"Joint13"};
  const Character& c = Loaded(AssetsDir() / "ogre-ninja/ninja.glb", options);
  EXPECT_GT(c.report.dropped_prop_vertices, 0);
  const absl::StatusOr<Mesh> ref = ReadMesh(EvalDir() / "meshes/ogre__ninja.obj");
  ASSERT_TRUE(ref.ok()) << ref.status();
  const float h = HeightOf(ref->vertices);
  EXPECT_LT(NearestDistances(ref->vertices, c.rest.vertices).maxCoeff() / h, 1e-3);
  EXPECT_LT(NearestDistances(c.rest.vertices, ref->vertices).maxCoeff() / h, 1e-3);

  options.held_prop_bones = {"NoSuchBone"};
  const absl::StatusOr<Character> bad =
      LoadCharacter(AssetsDir() / "ogre-ninja/ninja.glb", options);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("NoSuchBone"), std::string::npos);
}

TEST(CharacterOptionsTest, HeldPropsUnderHandSlotsAreDroppedUnlessAsked) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path knight = AssetsDir() / "kaykit-adventurers/Knight.glb";
  const Character& dropped = Loaded(knight);
  EXPECT_EQ(dropped.report.dropped_meshes.size(), 7u);  // swords and shields
  CharacterLoadOptions keep;
  keep.drop_held_props = false;
  absl::StatusOr<Character> kept = LoadCharacter(knight, keep);
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_TRUE(kept->report.dropped_meshes.empty());
  EXPECT_GT(kept->rest.num_vertices(), dropped.rest.num_vertices());
}

}  // namespace
}  // namespace rigless

namespace rigless {
namespace {

// Issue 14: every primitive keeps a map back from the rest mesh to its own vertices, dropped
// pieces included, so results can be put back on the user's asset.
TEST(CharacterSourcesTest, KnightMapsEveryFileVertex) {
  RIGLESS_REQUIRE_SHARED();
  const absl::StatusOr<Character> knight =
      LoadCharacter(*testing::SharedDir() / "assets/kaykit-adventurers/Knight.glb");
  ASSERT_TRUE(knight.ok()) << knight.status();
  ASSERT_EQ(knight->sources.size(), 15u);
  int file_vertices = 0, dropped = 0, skinned = 0;
  std::vector<char> referenced(knight->rest.num_vertices(), 0);
  for (const MeshSource& s : knight->sources) {
    file_vertices += s.num_vertices();
    dropped += s.binding == MeshSource::Binding::kDropped;
    skinned += s.binding == MeshSource::Binding::kSkinned;
    EXPECT_EQ(s.dominant_joint.size(), s.rest_vertex.size());
    for (int v = 0; v < s.num_vertices(); ++v) {
      if (s.binding == MeshSource::Binding::kDropped) {
        EXPECT_EQ(s.rest_vertex[v], -1) << s.node_name;
        continue;
      }
      ASSERT_GE(s.rest_vertex[v], 0) << s.node_name << " vertex " << v;
      referenced[s.rest_vertex[v]] = 1;
    }
    if (s.binding == MeshSource::Binding::kDropped) {
      EXPECT_NE(s.drop_reason.find("held prop"), std::string::npos);
      EXPECT_GE(s.joint, 0);
    }
  }
  EXPECT_EQ(file_vertices, 7024);  // the file's own vertex count, all 15 primitives
  EXPECT_EQ(dropped, 7);           // 5 shields and 2 swords in the hand slots
  EXPECT_EQ(skinned, 6);
  EXPECT_EQ(std::count(referenced.begin(), referenced.end(), 1), knight->rest.num_vertices());
}

}  // namespace
}  // namespace rigless
