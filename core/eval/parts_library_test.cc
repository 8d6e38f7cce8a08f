#include "core/eval/parts_library.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/io/mesh_io.h"
#include "tests/testing/shared_assets.h"
#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

TEST(CharacterKeyTest, StripsOnlyAProportionsVariantSuffix) {
  EXPECT_EQ(CharacterKey("meshes/kaykit__Knight__v1.obj"), "kaykit__Knight");
  EXPECT_EQ(CharacterKey("/a/b/zeroad__horse__v12.obj"), "zeroad__horse");
  EXPECT_EQ(CharacterKey("meshes/kaykit__Knight.obj"), "kaykit__Knight");
  EXPECT_EQ(CharacterKey("x__v.obj"), "x__v");
  EXPECT_EQ(CharacterKey("x__vintage.obj"), "x__vintage");
  EXPECT_EQ(CharacterKey("x__v1b.obj"), "x__v1b");
}

TEST(PartFamilyTest, LastGroupComponentWithQuadrupedAsAnimal) {
  EXPECT_EQ(PartFamily("same-skeleton/humanoid"), "humanoid");
  EXPECT_EQ(PartFamily("approx/quadruped"), "animal");
  EXPECT_EQ(PartFamily("sequence/animal"), "animal");
  EXPECT_EQ(PartFamily("same-skeleton/fish"), "fish");
  EXPECT_EQ(PartFamily("bird"), "bird");
}

// A column of boxes along Y with gaps between them (no coincident vertices), 8 vertices each.
Mesh Column(int boxes) {
  std::vector<Mesh> parts;
  for (int k = 0; k < boxes; ++k) {
    parts.push_back(testing::Box({0, float(k), 0}, {1, float(k) + 0.6f, 1}));
  }
  return testing::Concat(parts);
}
std::vector<int32_t> ColumnParts(const std::vector<int32_t>& per_box) {
  std::vector<int32_t> parts;
  for (const int32_t p : per_box) parts.insert(parts.end(), 8, p);
  return parts;
}

LibraryCharacter Character(const std::string& file, const std::string& family,
                           const std::vector<int32_t>& per_box) {
  LibraryCharacter c;
  c.rest_mesh = file;
  c.character = CharacterKey(file);
  c.family = family;
  c.mesh = Column(static_cast<int>(per_box.size()));
  c.parts = ColumnParts(per_box);
  return c;
}

TEST(NearestPartsLabelerTest, MajorityOfCharactersInNormalisedFramesOwnCharacterLeftOut) {
  std::vector<LibraryCharacter> library = {
      Character("m/A.obj", "humanoid", {0, 1}),      // left out for the query "A"
      Character("m/A__v1.obj", "humanoid", {0, 1}),  // a variant of A: left out too
      Character("m/B.obj", "humanoid", {3, 4}),
      Character("m/C.obj", "humanoid", {3, 5}),
      Character("m/D.obj", "humanoid", {2, 5}),
      Character("m/F.obj", "fish", {7, 7}),  // another family: never votes
  };
  auto labeler = NearestPartsLabeler::Create(library);
  ASSERT_TRUE(labeler.ok()) << labeler.status();
  // The query is a two-box column at another scale and place: normalisation aligns it.
  Mesh query = Column(2);
  query.vertices = (3.0f * query.vertices).rowwise() + Eigen::RowVector3f(10, 4, -2);
  auto labels = labeler->Label(query.vertices, "humanoid", "A");
  ASSERT_TRUE(labels.ok()) << labels.status();
  // Bottom box: B and C say 3, D says 2. Top box: C and D say 5, B says 4.
  EXPECT_EQ(*labels, ColumnParts({3, 5}));

  // With A voting: bottom 0 (A, A__v1) ties 3 (B, C): the lower id wins.
  auto with_a = labeler->Label(query.vertices, "humanoid", "nobody");
  ASSERT_TRUE(with_a.ok()) << with_a.status();
  EXPECT_EQ((*with_a)[0], 0);

  EXPECT_THAT(labeler->Label(query.vertices, "fish", "F").status().message(),
              HasSubstr("no character of family \"fish\" besides \"F\""));
}

TEST(NearestPartsLabelerTest, FindsIdenticalMeshes) {
  std::vector<LibraryCharacter> library = {Character("m/A.obj", "humanoid", {0}),
                                           Character("m/B.obj", "humanoid", {0, 1})};
  const LibraryCharacter* found = FindIdenticalMesh(library, Column(2).vertices);
  ASSERT_NE(found, nullptr);
  EXPECT_EQ(found->rest_mesh, "m/B.obj");
  Vertices moved = Column(2).vertices;
  moved(3, 1) += 1e-4f;
  EXPECT_EQ(FindIdenticalMesh(library, moved), nullptr);
}

class PartsLibraryFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::FreshTestDir();
    for (const char* name : {"A", "B", "C"}) {
      ASSERT_TRUE(WriteMesh(dir_ / (std::string(name) + ".obj"), Column(1)).ok());
      std::ofstream(dir_ / (std::string(name) + ".txt")) << "0\n0\n0\n0\n1\n1\n1\n1\n";
    }
  }
  std::string Line(const char* id, const char* group, const char* s, const char* t,
                   bool parts) const {
    std::string line = std::string("{\"id\": \"") + id + "\", \"group\": \"" + group +
                       "\", \"source_rest\": \"" + s + ".obj\", \"source_posed\": \"" + s +
                       ".obj\", \"target_rest\": \"" + t + ".obj\", \"target_posed\": \"" + t +
                       ".obj\"";
    if (parts)
      line +=
          std::string(", \"source_parts\": \"") + s + ".txt\", \"target_parts\": \"" + t + ".txt\"";
    return line + "}\n";
  }
  fs::path dir_;
};

TEST_F(PartsLibraryFileTest, ReadsEachLabelledRestMeshOnceWithItsFamily) {
  std::ofstream(dir_ / "manifest.jsonl")
      << Line("1", "same-skeleton/quadruped", "A", "B", true)
      << Line("2", "approx/quadruped", "B", "A", true) << Line("3", "x/quadruped", "C", "C", false);
  auto library = ReadPartsLibrary(dir_ / "manifest.jsonl");
  ASSERT_TRUE(library.ok()) << library.status();
  ASSERT_EQ(library->size(), 2u);  // C has no parts file
  EXPECT_EQ((*library)[0].character, "A");
  EXPECT_EQ((*library)[0].family, "animal");
  EXPECT_EQ((*library)[1].parts.size(), 8u);
}

TEST_F(PartsLibraryFileTest, ARestMeshInTwoFamiliesIsAnError) {
  std::ofstream(dir_ / "manifest.jsonl") << Line("1", "same-skeleton/quadruped", "A", "B", true)
                                         << Line("2", "same-skeleton/humanoid", "B", "C", true);
  auto library = ReadPartsLibrary(dir_ / "manifest.jsonl");
  ASSERT_FALSE(library.ok());
  EXPECT_THAT(library.status().message(), HasSubstr("manifest.jsonl:2: rest mesh "));
  EXPECT_THAT(library.status().message(), HasSubstr("(family humanoid)"));
}

TEST_F(PartsLibraryFileTest, AManifestWithoutPartsIsNoLibrary) {
  std::ofstream(dir_ / "manifest.jsonl") << Line("1", "g/humanoid", "A", "B", false);
  EXPECT_THAT(ReadPartsLibrary(dir_ / "manifest.jsonl").status().message(),
              HasSubstr("has no rest mesh with a parts file"));
}

}  // namespace
}  // namespace rigless
