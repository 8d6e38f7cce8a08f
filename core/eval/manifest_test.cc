#include "core/eval/manifest.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

namespace rigless {
namespace {

using ::testing::HasSubstr;

constexpr char kTwoCases[] =
    R"({"id": "a/b/walk", "group": "same-skeleton/humanoid", "source_rest": "meshes/A.obj", )"
    R"("source_posed": "posed/A_walk.obj", "target_rest": "meshes/B.obj", )"
    R"("target_posed": "posed/B_walk.obj", "source_parts": "parts/A.txt", )"
    R"("target_parts": "parts/B.txt", "meta": {"clip": "walk", "time": 0.5}})"
    "\n\n"
    R"({"id": "a/c/run", "group": "approx/quadruped", "source_rest": "/abs/A.obj", )"
    R"("source_posed": "p/a.obj", "target_rest": "m/C.obj", "target_posed": "p/c.obj", )"
    R"("extra_field": 3})"
    "\n";

TEST(ManifestTest, ParsesCasesAndResolvesPathsAgainstTheManifestFolder) {
  auto cases = ParseManifest(kTwoCases, "/sets/dev", "manifest.jsonl");
  ASSERT_TRUE(cases.ok()) << cases.status();
  ASSERT_EQ(cases->size(), 2u);
  const EvalCase& a = (*cases)[0];
  EXPECT_EQ(a.id, "a/b/walk");
  EXPECT_EQ(a.group, "same-skeleton/humanoid");
  EXPECT_EQ(a.source_rest, "/sets/dev/meshes/A.obj");
  EXPECT_EQ(a.target_posed, "/sets/dev/posed/B_walk.obj");
  ASSERT_TRUE(a.target_parts.has_value());
  EXPECT_EQ(*a.target_parts, "/sets/dev/parts/B.txt");
  EXPECT_EQ(a.line, 1);
  EXPECT_THAT(a.meta_json, HasSubstr("\"clip\":\"walk\""));

  const EvalCase& b = (*cases)[1];
  EXPECT_EQ(b.line, 3);  // the blank line 2 is skipped but counted
  EXPECT_EQ(b.source_rest, "/abs/A.obj");
  EXPECT_FALSE(b.source_parts.has_value());
  EXPECT_FALSE(b.target_parts.has_value());
  EXPECT_EQ(b.meta_json, "");
}

struct BadLine {
  const char* text;
  const char* message;
};

class ManifestErrorTest : public ::testing::TestWithParam<BadLine> {};

TEST_P(ManifestErrorTest, NamesTheLineAndTheProblem) {
  const std::string text =
      std::string(R"({"id": "ok", "group": "g", "source_rest": "a", )"
                  R"("source_posed": "b", "target_rest": "c", "target_posed": "d"})") +
      "\n" + GetParam().text + "\n";
  auto cases = ParseManifest(text, "/x", "set/manifest.jsonl");
  ASSERT_FALSE(cases.ok());
  EXPECT_EQ(cases.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(cases.status().message(), HasSubstr(GetParam().message));
}

INSTANTIATE_TEST_SUITE_P(
    Lines, ManifestErrorTest,
    ::testing::Values(
        BadLine{"{\"id\": \"x\",", "set/manifest.jsonl:2: not valid JSON"},
        BadLine{"[1, 2]", "set/manifest.jsonl:2: expected a JSON object"},
        BadLine{R"({"id": "x", "group": "g", "source_rest": "a", "source_posed": "b",)"
                R"( "target_rest": "c"})",
                "set/manifest.jsonl:2: missing required field \"target_posed\""},
        BadLine{R"({"id": 7, "group": "g", "source_rest": "a", "source_posed": "b",)"
                R"( "target_rest": "c", "target_posed": "d"})",
                "set/manifest.jsonl:2: field \"id\" must be a non-empty string"},
        BadLine{R"({"id": "x", "group": "", "source_rest": "a", "source_posed": "b",)"
                R"( "target_rest": "c", "target_posed": "d"})",
                "field \"group\" must be a non-empty string"},
        BadLine{R"({"id": "x", "group": "g", "source_rest": "a", "source_posed": "b",)"
                R"( "target_rest": "c", "target_posed": "d", "target_parts": 3})",
                "set/manifest.jsonl:2: field \"target_parts\" must be a non-empty string"},
        BadLine{R"({"id": "ok", "group": "g", "source_rest": "a", "source_posed": "b",)"
                R"( "target_rest": "c", "target_posed": "d"})",
                "set/manifest.jsonl:2: duplicate id \"ok\" (first on line 1)"}));

std::filesystem::path WriteTemp(const std::string& name, const std::string& text) {
  const std::filesystem::path path = std::filesystem::path(::testing::TempDir()) / name;
  std::ofstream(path) << text;
  return path;
}

TEST(ManifestTest, ReadManifestReportsMissingAndEmptyFiles) {
  auto missing = ReadManifest("/nonexistent/manifest.jsonl");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message(), HasSubstr("/nonexistent/manifest.jsonl"));

  auto empty = ReadManifest(WriteTemp("empty_manifest.jsonl", "\n\n"));
  ASSERT_FALSE(empty.ok());
  EXPECT_THAT(empty.status().message(), HasSubstr("has no cases"));
}

TEST(ManifestTest, ReadManifestUsesItsFolderAsBase) {
  const auto path = WriteTemp("base_manifest.jsonl", kTwoCases);
  auto cases = ReadManifest(path);
  ASSERT_TRUE(cases.ok()) << cases.status();
  EXPECT_EQ((*cases)[0].source_rest, path.parent_path() / "meshes/A.obj");
}

TEST(ManifestTest, PartsFileIsReadAndChecked) {
  const auto good = WriteTemp("good_parts.txt", "0\n4\n17\n");
  auto ids = ReadPartsFile(good, 3);
  ASSERT_TRUE(ids.ok()) << ids.status();
  EXPECT_EQ(*ids, (std::vector<int32_t>{0, 4, 17}));

  auto wrong_count = ReadPartsFile(good, 4);
  ASSERT_FALSE(wrong_count.ok());
  EXPECT_THAT(wrong_count.status().message(), HasSubstr("has 3 ids, its mesh has 4 vertices"));

  auto bad = ReadPartsFile(WriteTemp("bad_parts.txt", "0\n1.5\n"), -1);
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.status().message(), HasSubstr("bad_parts.txt:2: \"1.5\" is not a part id"));

  auto negative = ReadPartsFile(WriteTemp("neg_parts.txt", "-2\n"), -1);
  EXPECT_FALSE(negative.ok());
}

}  // namespace
}  // namespace rigless
