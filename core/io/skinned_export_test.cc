#include "core/io/skinned_export.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "core/base/read_file.h"
#include "core/skinning/lbs_fit.h"
#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// A part skin for a loaded character with its own bone weights as the "parts" (K = J, top 8)
// and random rigid motion of every part: what BuildPartSkin gets from a retarget.
struct Fixture {
  Character character;
  SparseWeights weights;
  PartCentres centres;
  PartSkin skin;
};

Fixture MakeFixture(const fs::path& file, int frames, int influences) {
  Fixture f;
  absl::StatusOr<Character> loaded = LoadCharacter(file);
  EXPECT_TRUE(loaded.ok()) << loaded.status();
  f.character = *std::move(loaded);
  DenseWeights dense = f.character.weights;
  f.weights = *TopK(dense, 8);
  f.centres = *PartWeightedCentres(f.character.rest.vertices, f.weights);
  std::mt19937 rng(5);
  std::normal_distribution<float> n(0.0f, 1.0f);
  const float height =
      f.character.rest.vertices.col(1).maxCoeff() - f.character.rest.vertices.col(1).minCoeff();
  std::vector<PartTransforms> transforms;
  for (int frame = 0; frame < frames; ++frame) {
    PartTransforms t = PartTransforms::Identity(f.weights.num_parts);
    for (int k = 0; k < t.num_parts(); ++k) {
      const Eigen::Vector3f axis(n(rng), n(rng), n(rng));
      t.rotations[k] =
          Eigen::AngleAxisf(0.2f * frame / frames, axis.normalized()).toRotationMatrix();
      t.translations[k] = 0.02f * height * frame * Eigen::Vector3f(n(rng), n(rng), n(rng));
    }
    transforms.push_back(t);
  }
  absl::StatusOr<PartSkin> skin =
      BuildPartSkin(f.character.rest, &f.character, f.weights, f.centres, transforms, {},
                    f.character.skeleton.joint_names, 30, influences);
  EXPECT_TRUE(skin.ok()) << skin.status();
  f.skin = *std::move(skin);
  return f;
}

nlohmann::json GlbJson(const fs::path& path) {
  absl::StatusOr<std::string> bytes = ReadFileBytes(path, "glb");
  if (!bytes.ok() || bytes->size() < 20) return nullptr;
  const uint32_t length = static_cast<uint8_t>((*bytes)[12]) |
                          static_cast<uint8_t>((*bytes)[13]) << 8 |
                          static_cast<uint8_t>((*bytes)[14]) << 16 |
                          static_cast<uint32_t>(static_cast<uint8_t>((*bytes)[15])) << 24;
  return nlohmann::json::parse(bytes->substr(20, length));
}

// Every vertex of `posed` (a reloaded file's frame) next to the expected position of the
// original rest vertex at the same rest position: the file plays what the skin computes.
double WorstPlaybackError(const Mesh& original_rest, const Vertices& expected,
                          const Mesh& reloaded_rest, const Vertices& posed, int* matched) {
  double worst = 0;
  *matched = 0;
  for (int i = 0; i < reloaded_rest.num_vertices(); ++i) {
    int best = -1;
    float best_distance = 1e-5f;
    for (int j = 0; j < original_rest.num_vertices(); ++j) {
      const float d = (original_rest.vertices.row(j) - reloaded_rest.vertices.row(i)).norm();
      if (d < best_distance) {
        best_distance = d;
        best = j;
      }
    }
    if (best < 0) continue;
    ++*matched;
    worst = std::max<double>(worst, (posed.row(i) - expected.row(best)).norm());
  }
  return worst;
}

TEST(SkinnedExportTest, KnightGlbKeepsTheAssetAndPlaysTheSkin) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path knight = *testing::SharedDir() / "assets/kaykit-adventurers/Knight.glb";
  const Fixture f = MakeFixture(knight, 5, 8);
  const fs::path out = fs::path(::testing::TempDir()) / "knight_skinned.glb";
  SkinnedWriteReport report;
  ASSERT_TRUE(
      WriteSkinnedAsset(knight, f.character.sources, nullptr, &f.character, f.skin, out, &report)
          .ok());
  EXPECT_EQ(report.writer, "glTF document edit");
  EXPECT_EQ(report.skinned_primitives, 6);
  EXPECT_EQ(report.reparented_nodes, 9);  // 5 shields, 2 swords, helmet, cape
  // (the third sword, 1H_Sword_Offhand, hangs under the offhand slot too: 5 + 2 + 2 = 9)

  const nlohmann::json in = GlbJson(knight), j = GlbJson(out);
  int primitives = 0, with_uv = 0;
  for (const auto& mesh : j["meshes"]) {
    for (const auto& prim : mesh["primitives"]) {
      ++primitives;
      with_uv += prim["attributes"].contains("TEXCOORD_0") && prim["attributes"].contains("NORMAL");
      EXPECT_EQ(prim["material"], 0);
    }
  }
  EXPECT_EQ(primitives, 15);
  EXPECT_EQ(with_uv, 15);
  EXPECT_EQ(j["materials"], in["materials"]);
  EXPECT_EQ(j["textures"], in["textures"]);
  EXPECT_EQ(j["images"].size(), 1u);
  EXPECT_EQ(j["animations"].size(), 1u);
  EXPECT_EQ(j["animations"][0]["name"], "rigless");
  EXPECT_THAT(j["asset"]["extras"]["rigless"]["replaced"].get<std::string>(),
              HasSubstr("1 skin(s) and 76 animation(s) were replaced"));
  // The old clips' data is gone: the file is far smaller than the input.
  EXPECT_LT(fs::file_size(out), fs::file_size(knight));

  // Reloaded, the file plays exactly what PlayPartSkin computes.
  absl::StatusOr<Character> reloaded = LoadCharacter(out);
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  EXPECT_EQ(reloaded->sources.size(), 15u);
  ASSERT_EQ(reloaded->clips.size(), 1u);
  const float height =
      f.character.rest.vertices.col(1).maxCoeff() - f.character.rest.vertices.col(1).minCoeff();
  for (int frame : {0, 2, 4}) {
    const Vertices posed = PoseAtTime(*reloaded, 0, frame / 30.0);
    int matched = 0;
    const double error =
        WorstPlaybackError(f.character.rest, PlayPartSkin(f.character.rest, f.skin, frame),
                           reloaded->rest, posed, &matched);
    EXPECT_GT(matched, f.character.rest.num_vertices() * 9 / 10) << "frame " << frame;
    EXPECT_LT(error, 1e-5 * height) << "frame " << frame;
  }
}

TEST(SkinnedExportTest, KnightFbxAndColladaKeepEveryPrimitive) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path knight = *testing::SharedDir() / "assets/kaykit-adventurers/Knight.glb";
  const Fixture f = MakeFixture(knight, 3, 4);
  for (const char* name : {"knight_skinned.fbx", "knight_skinned.dae"}) {
    const fs::path out = fs::path(::testing::TempDir()) / name;
    SkinnedWriteReport report;
    ASSERT_TRUE(
        WriteSkinnedAsset(knight, f.character.sources, nullptr, &f.character, f.skin, out, &report)
            .ok())
        << name;
    EXPECT_THAT(report.writer, HasSubstr("assimp"));
    absl::StatusOr<Character> reloaded = LoadCharacter(out);
    ASSERT_TRUE(reloaded.ok()) << name << ": " << reloaded.status();
    EXPECT_EQ(reloaded->sources.size(), 15u) << name;
    EXPECT_EQ(reloaded->skeleton.num_joints(), f.skin.num_joints()) << name;
  }
}

TEST(SkinnedExportTest, PlainMeshTargetGetsOneSkinnedMesh) {
  Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  mesh.faces.resize(4, 3);
  mesh.faces << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  SparseWeights w;
  w.num_parts = 2;
  w.parts.resize(4, 2);
  w.parts << 0, 1, 0, 1, 1, 0, 1, 0;
  w.weights.resize(4, 2);
  w.weights << 1, 0, 0.75f, 0.25f, 1, 0, 0.5f, 0.5f;
  const PartCentres centres = *PartWeightedCentres(mesh.vertices, w);
  PartTransforms t = PartTransforms::Identity(2);
  t.translations[1] = Eigen::Vector3f(0, 0.5f, 0);
  const PartSkin skin = *BuildPartSkin(mesh, nullptr, w, centres, {PartTransforms::Identity(2), t},
                                       {"a", ""}, {"a"}, 10, 2);
  EXPECT_EQ(skin.joint_names, (std::vector<std::string>{"a_part", "part_1"}));
  const Vertices played = PlayPartSkin(mesh, skin, 1);
  EXPECT_NEAR(played(1, 1), 0.125f, 1e-6f);  // 0.25 of the 0.5 lift
  const fs::path out = fs::path(::testing::TempDir()) / "plain_skinned.glb";
  ASSERT_TRUE(
      WriteSkinnedAsset("tetra.obj", SourcesForPlainMesh(mesh, "tetra"), &mesh, nullptr, skin, out)
          .ok());
  absl::StatusOr<Character> reloaded = LoadCharacter(out);
  ASSERT_TRUE(reloaded.ok()) << reloaded.status();
  ASSERT_EQ(reloaded->clips.size(), 1u);
}

TEST(SkinnedExportTest, UnknownOutputExtensionIsAnErrorBeforeReading) {
  PartSkin skin;
  const absl::Status status =
      WriteSkinnedAsset("/does/not/exist.glb", {}, nullptr, nullptr, skin, "result.usdz");
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("unknown extension '.usdz'"));
  EXPECT_THAT(status.message(), HasSubstr(".glb, .gltf, .fbx, .dae"));
}

// The Khronos validator (npm gltf-validator, scripts/install-node-tools) finds no error in
// the edited Knight.
TEST(SkinnedExportTest, KhronosValidatorAcceptsTheEditedDocument) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path script = testing::RepoDir() / "scripts/validate-gltf.js";
  const fs::path package = testing::RepoDir() / "out/tools/node_modules/gltf-validator";
  if (!fs::exists(package) || std::system("node --version > /dev/null 2>&1") != 0) {
    if (testing::RunningUnderCi()) FAIL() << "gltf-validator missing under CI: " << package;
    GTEST_SKIP() << "gltf-validator not installed (scripts/install-node-tools)";
  }
  const fs::path knight = *testing::SharedDir() / "assets/kaykit-adventurers/Knight.glb";
  const Fixture f = MakeFixture(knight, 4, 8);
  const fs::path out = fs::path(::testing::TempDir()) / "knight_validate.glb";
  ASSERT_TRUE(
      WriteSkinnedAsset(knight, f.character.sources, nullptr, &f.character, f.skin, out).ok());
  const fs::path log = fs::path(::testing::TempDir()) / "validator.json";
  const int rc = std::system(
      ("node " + script.string() + " " + out.string() + " > " + log.string() + " 2>&1").c_str());
  const std::string text = *ReadFileBytes(log, "validator output");
  EXPECT_EQ(rc, 0) << text;
  EXPECT_THAT(text, HasSubstr("\"numErrors\": 0"));
  EXPECT_THAT(text, HasSubstr("\"numWarnings\": 0"));
}

}  // namespace
}  // namespace rigless
