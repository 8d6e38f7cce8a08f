#include "core/eval/runner.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <map>
#include <set>

#include "core/io/mesh_io.h"
#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

Mesh Rectangle(float width, float height) {
  Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << 0, 0, 0,  //
      width, 0, 0,           //
      width, height, 0,      //
      0, height, 0;
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2,  //
      0, 2, 3;
  return mesh;
}

Mesh Shifted(Mesh mesh, float dx) {
  mesh.vertices.col(0).array() += dx;
  return mesh;
}

// A three-case set in a fresh folder: characters A (h = 2) and B (h = 4), every
// ground-truth pose = the rest mesh shifted along x by `kShift`.
constexpr float kShift = 0.5f;

class SyntheticSet : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::FreshTestDir();
    fs::create_directories(dir_ / "m");
    ASSERT_TRUE(WriteMesh(dir_ / "m/A.obj", Rectangle(1, 2)).ok());
    ASSERT_TRUE(WriteMesh(dir_ / "m/B.obj", Rectangle(1, 4)).ok());
    ASSERT_TRUE(WriteMesh(dir_ / "m/A_pose.obj", Shifted(Rectangle(1, 2), kShift)).ok());
    ASSERT_TRUE(WriteMesh(dir_ / "m/B_pose.obj", Shifted(Rectangle(1, 4), kShift)).ok());
    std::ofstream(dir_ / "m/A.txt") << "0\n0\n1\n1\n";
    std::ofstream(dir_ / "m/B.txt") << "0\n1\n1\n1\n";
    const auto line = [](const char* id, const char* group, const char* s, const char* t) {
      return std::string("{\"id\": \"") + id + "\", \"group\": \"" + group +
             "\", \"source_rest\": \"m/" + s + ".obj\", \"source_posed\": \"m/" + s +
             "_pose.obj\", \"target_rest\": \"m/" + t + ".obj\", \"target_posed\": \"m/" + t +
             "_pose.obj\", \"source_parts\": \"m/" + s + ".txt\", \"target_parts\": \"m/" + t +
             ".txt\"}\n";
    };
    std::ofstream(dir_ / "manifest.jsonl")
        << line("x/a-b", "g1/x", "A", "B") << line("x/b-a", "g1/x", "B", "A")
        << line("y/a-a", "g2/y", "A", "A");
    auto cases = ReadManifest(dir_ / "manifest.jsonl");
    ASSERT_TRUE(cases.ok()) << cases.status();
    cases_ = *std::move(cases);
  }

  fs::path dir_;
  std::vector<EvalCase> cases_;
};

TEST_F(SyntheticSet, IdentityBaselineMatchesHandComputedMeans) {
  auto report = RunEvaluation(cases_, *MakeIdentityPredictor());
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->groups.size(), 2u);
  // Every vertex is kShift off: MVE = 0.5 / h × 100 = 12.5 (target B) or 25 (target A).
  EXPECT_EQ(report->groups[0].group, "g1/x");
  EXPECT_EQ(report->groups[0].cases, 2);
  EXPECT_NEAR(report->groups[0].mve_percent, (12.5 + 25.0) / 2, 1e-4);
  EXPECT_EQ(report->groups[1].cases, 1);
  EXPECT_NEAR(report->groups[1].mve_percent, 25.0, 1e-4);
  EXPECT_EQ(report->overall.cases, 3);
  EXPECT_NEAR(report->overall.mve_percent, (12.5 + 25.0 + 25.0) / 3, 1e-4);
  // A pure translation: nothing for PMD and edge error; the identity has no parts.
  EXPECT_NEAR(report->overall.pmd_milli, 0.0, 1e-6);
  EXPECT_NEAR(report->overall.edge_error, 0.0, 1e-6);
  EXPECT_FALSE(report->groups[0].parts.has_value());
  EXPECT_FALSE(report->overall.parts.has_value());
  EXPECT_EQ(report->predictor, "identity");
}

TEST_F(SyntheticSet, PredictionsFolderRoundTripScoresZero) {
  const fs::path out = dir_ / "predictions";
  fs::create_directories(out);
  for (const EvalCase& c : cases_) {
    auto truth = ReadMesh(c.target_posed);
    ASSERT_TRUE(truth.ok()) << truth.status();
    ASSERT_TRUE(WriteMesh(out / PredictionFileName(c.id), *truth).ok());
  }
  EXPECT_TRUE(fs::exists(out / "x__a-b.obj"));
  auto predictor = CreatePredictor("predictions", {.folder = out});
  ASSERT_TRUE(predictor.ok()) << predictor.status();
  auto report = RunEvaluation(cases_, **predictor);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->cases.size(), 3u);
  for (const CaseResult& c : report->cases) {
    EXPECT_NEAR(c.metrics.mve_percent, 0.0, 1e-5) << c.id;
    EXPECT_NEAR(c.metrics.pmd_milli, 0.0, 1e-8) << c.id;
    EXPECT_NEAR(c.metrics.edge.mean_relative_error, 0.0, 1e-6) << c.id;
  }
}

TEST_F(SyntheticSet, MissingPredictionsAreCountedAndNamedBeforeAnyWork) {
  const fs::path out = dir_ / "partial";
  fs::create_directories(out);
  ASSERT_TRUE(WriteMesh(out / PredictionFileName("x/b-a"), Rectangle(1, 2)).ok());
  auto report = RunEvaluation(cases_, *MakePredictionsFolderPredictor(out));
  ASSERT_FALSE(report.ok());
  EXPECT_EQ(report.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(report.status().message(), HasSubstr("lacks 2 of 3 prediction files"));
  EXPECT_THAT(report.status().message(), HasSubstr("x__a-b.obj, y__a-a.obj"));
}

TEST_F(SyntheticSet, WrongSizedPredictionNamesTheCase) {
  const fs::path out = dir_ / "wrong";
  fs::create_directories(out);
  for (const EvalCase& c : cases_) {
    Mesh triangle;
    triangle.vertices = Rectangle(1, 2).vertices.topRows(3);
    triangle.faces.resize(1, 3);
    triangle.faces << 0, 1, 2;
    ASSERT_TRUE(WriteMesh(out / PredictionFileName(c.id), triangle).ok());
  }
  auto report = RunEvaluation(cases_, *MakePredictionsFolderPredictor(out));
  ASSERT_FALSE(report.ok());
  EXPECT_THAT(report.status().message(),
              HasSubstr("case x/a-b: prediction has 3 vertices, target has 4"));
}

// Predicts the ground truth and reports predicted parts = ground-truth parts relabelled
// (+10), which is perfectly consistent. Reads the files a real method must not read.
class OraclePredictor : public Predictor {
 public:
  std::string name() const override { return "oracle"; }
  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    Prediction p;
    auto truth = ReadMesh(request.eval_case.target_posed);
    if (!truth.ok()) return truth.status();
    p.target_posed = truth->vertices;
    auto source = ReadPartsFile(*request.eval_case.source_parts);
    auto target = ReadPartsFile(*request.eval_case.target_parts);
    if (!source.ok() || !target.ok()) return absl::InternalError("parts");
    for (int32_t& id : *source) id += 10;
    for (int32_t& id : *target) id += 10;
    p.source_rest_parts = *source;
    p.target_rest_parts = *target;
    return p;
  }
};

TEST_F(SyntheticSet, PartConsistencyIsComputedPerGroupFromPredictedParts) {
  OraclePredictor oracle;
  auto report = RunEvaluation(cases_, oracle);
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_TRUE(report->groups[0].parts.has_value());
  EXPECT_EQ(report->groups[0].parts->num_characters, 2);  // A and B
  EXPECT_DOUBLE_EQ(report->groups[0].parts->pred_to_gt, 1.0);
  EXPECT_DOUBLE_EQ(report->groups[0].parts->gt_to_pred, 1.0);
  EXPECT_EQ(report->groups[1].parts->num_characters, 1);  // only A
  ASSERT_TRUE(report->overall.parts.has_value());
  EXPECT_DOUBLE_EQ(report->overall.parts->pred_to_gt, 1.0);

  const std::string table = FormatReportTable(*report);
  EXPECT_THAT(table, HasSubstr("| g1/x "));
  EXPECT_THAT(table, HasSubstr("1.000"));
  const std::string json = ReportToJson(*report);
  EXPECT_THAT(json, HasSubstr("\"pred_to_gt\": 1.0"));
  EXPECT_THAT(json, HasSubstr("\"id\": \"y/a-a\""));
}

// Counts BeginStream calls and reports parts 0..(id of the case's target height) for both
// meshes: 2 distinct ids for A (h = 2), 4 for B (h = 4), to check parts used.
class CountingPredictor : public Predictor {
 public:
  std::string name() const override { return "counting"; }
  void BeginStream() override { ++streams; }
  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    Prediction p;
    p.target_posed = request.target_rest.vertices;
    const auto parts = [](const Mesh& mesh) {
      const int distinct = static_cast<int>(mesh.vertices.col(1).maxCoeff());
      std::vector<int32_t> ids(mesh.num_vertices());
      for (int i = 0; i < mesh.num_vertices(); ++i) ids[i] = i % distinct;
      return ids;
    };
    p.source_rest_parts = parts(request.source_rest);
    p.target_rest_parts = parts(request.target_rest);
    return p;
  }
  int streams = 0;
};

TEST_F(SyntheticSet, EveryCaseIsItsOwnStreamAndPartsUsedAreCountedPerCharacter) {
  CountingPredictor predictor;
  auto report = RunEvaluation(cases_, predictor);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(predictor.streams, 3);
  // g1/x has A and B (once each although both cases use both); g2/y has A.
  ASSERT_EQ(report->characters.size(), 3u);
  EXPECT_EQ(report->characters[0].group, "g1/x");
  EXPECT_THAT(report->characters[0].rest_mesh, HasSubstr("A.obj"));
  EXPECT_EQ(report->characters[0].parts_used, 2);
  EXPECT_EQ(report->characters[0].ground_truth_parts, 2);  // A.txt: 0 0 1 1
  EXPECT_EQ(report->characters[1].parts_used, 4);
  ASSERT_TRUE(report->groups[0].parts_used.has_value());
  EXPECT_EQ(report->groups[0].parts_used->characters, 2);
  EXPECT_DOUBLE_EQ(report->groups[0].parts_used->mean, 3.0);
  EXPECT_EQ(report->groups[0].parts_used->min, 2);
  EXPECT_EQ(report->groups[0].parts_used->max, 4);
  EXPECT_EQ(report->overall.parts_used->characters, 3);
  EXPECT_THAT(FormatReportTable(*report), HasSubstr("3.0 (2-4)"));
  const std::string json = ReportToJson(*report);
  EXPECT_THAT(json, HasSubstr("\"parts_used\": 4"));
  EXPECT_THAT(json, HasSubstr("\"ground_truth_parts\": 2"));

  // Predictors without parts have none.
  auto identity = RunEvaluation(cases_, *MakeIdentityPredictor());
  ASSERT_TRUE(identity.ok());
  EXPECT_TRUE(identity->characters.empty());
  EXPECT_FALSE(identity->overall.parts_used.has_value());
}

TEST_F(SyntheticSet, GroupPrefixAndLimitSelectCases) {
  EvalOptions options;
  options.group_prefix = "g1/";
  options.limit = 1;
  auto selected = SelectCases(cases_, options);
  ASSERT_TRUE(selected.ok()) << selected.status();
  ASSERT_EQ(selected->size(), 1u);
  EXPECT_EQ((*selected)[0].id, "x/a-b");

  options.group_prefix = "same-skeleton";
  auto none = SelectCases(cases_, options);
  ASSERT_FALSE(none.ok());
  EXPECT_THAT(none.status().message(), HasSubstr("starting with \"same-skeleton\""));
}

TEST_F(SyntheticSet, MissingMeshFileNamesCaseAndPath) {
  fs::remove(dir_ / "m/B_pose.obj");
  auto report = RunEvaluation(cases_, *MakeIdentityPredictor());
  ASSERT_FALSE(report.ok());
  EXPECT_THAT(report.status().message(), HasSubstr("case x/a-b: "));
  EXPECT_THAT(report.status().message(), HasSubstr("B_pose.obj"));
}

TEST(PredictorFactoryTest, UnknownNamesAndBadArgumentsAreRejected) {
  auto unknown = CreatePredictor("magic", {});
  ASSERT_FALSE(unknown.ok());
  EXPECT_THAT(unknown.status().message(), HasSubstr("known: identity, predictions"));
  EXPECT_THAT(unknown.status().message(), HasSubstr("oracle, nn-parts, self-fit"));
  EXPECT_THAT(CreatePredictor("identity", {.folder = "x"}).status().message(),
              HasSubstr("\"identity\" does not take folder"));
  EXPECT_THAT(CreatePredictor("predictions", {}).status().message(),
              HasSubstr("\"predictions\" needs folder"));
  EXPECT_THAT(CreatePredictor("nn-parts", {.smooth_steps = 3}).status().message(),
              HasSubstr("needs library"));
  EXPECT_THAT(CreatePredictor("oracle", {.weights = "w", .smooth_steps = 2}).status().message(),
              HasSubstr("does not take weights"));
  EXPECT_THAT(CreatePredictor("model", {.weights = "w", .smooth_steps = 2}).status().message(),
              HasSubstr("does not take smooth_steps"));
  EXPECT_THAT(CreatePredictor("identity", {.temporal_smoothing = 0.5f}).status().message(),
              HasSubstr("does not take temporal_smoothing"));
  EXPECT_EQ(PredictionFileName("a/b/c"), "a__b__c.obj");
  // Every kind's options are documented consistently: what it needs it accepts.
  for (const PredictorKind& kind : PredictorKinds()) {
    EXPECT_EQ(kind.needs & ~kind.accepts, 0u) << kind.name;
  }
}

TEST(DevSetTest, IdentityBaselineMovesEveryGroupAndMatchesADirectComputation) {
  RIGLESS_REQUIRE_SHARED();
  auto cases = ReadManifest(*rigless::testing::SharedDir() / "eval/dev/manifest.jsonl");
  ASSERT_TRUE(cases.ok()) << cases.status();
  auto report = RunEvaluation(*cases, *MakeIdentityPredictor());
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->overall.cases, static_cast<int>(cases->size()));
  std::set<std::string> groups;
  for (const EvalCase& c : *cases) groups.insert(c.group);
  EXPECT_EQ(report->groups.size(), groups.size());
  for (const GroupSummary& g : report->groups) {
    EXPECT_GT(g.mve_percent, 0.0) << g.group;
    EXPECT_GT(g.pmd_milli, 0.0) << g.group;
  }

  // Recompute MVE of one case from the files, independently of core/quality.
  const EvalCase& c = (*cases)[cases->size() / 2];
  auto rest = ReadMesh(c.target_rest);
  auto posed = ReadMesh(c.target_posed);
  ASSERT_TRUE(rest.ok() && posed.ok());
  double lo = rest->vertices(0, 1), hi = lo, sum = 0;
  for (int i = 0; i < rest->num_vertices(); ++i) {
    lo = std::min<double>(lo, rest->vertices(i, 1));
    hi = std::max<double>(hi, rest->vertices(i, 1));
    double d2 = 0;
    for (int k = 0; k < 3; ++k) {
      const double d = double(rest->vertices(i, k)) - double(posed->vertices(i, k));
      d2 += d * d;
    }
    sum += std::sqrt(d2);
  }
  const double expected = 100.0 * sum / rest->num_vertices() / (hi - lo);
  const CaseResult& result = report->cases[cases->size() / 2];
  ASSERT_EQ(result.id, c.id);
  EXPECT_NEAR(result.metrics.mve_percent, expected, 1e-9 * expected);
  EXPECT_GT(expected, 0.0);
}

TEST(DevSetTest, GroundTruthPartsAreFullyConsistentInEveryGroup) {
  RIGLESS_REQUIRE_SHARED();
  auto cases = ReadManifest(*rigless::testing::SharedDir() / "eval/dev/manifest.jsonl");
  ASSERT_TRUE(cases.ok()) << cases.status();
  OraclePredictor oracle;
  auto report = RunEvaluation(*cases, oracle);
  ASSERT_TRUE(report.ok()) << report.status();
  for (const GroupSummary& g : report->groups) {
    ASSERT_TRUE(g.parts.has_value()) << g.group;
    EXPECT_GT(g.parts->num_characters, 1) << g.group;
    EXPECT_DOUBLE_EQ(g.parts->pred_to_gt, 1.0) << g.group;
    EXPECT_DOUBLE_EQ(g.parts->gt_to_pred, 1.0) << g.group;
    EXPECT_NEAR(g.mve_percent, 0.0, 1e-12) << g.group;
  }
}

}  // namespace
}  // namespace rigless
