#include "core/eval/part_predictors.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "core/eval/runner.h"
#include "core/eval/sequence.h"
#include "core/io/mesh_io.h"
#include "tests/testing/shared_assets.h"
#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

constexpr int kBoxes = 3;  // parts 0, 1, 2 from the bottom

// A column of boxes with gaps (8 vertices each), scaled and moved.
Mesh Column(float scale, const Eigen::Vector3f& at) {
  std::vector<Mesh> boxes;
  for (int k = 0; k < kBoxes; ++k) {
    const Eigen::Vector3f lo(0, 1.0f * k, 0), hi(0.5f, 1.0f * k + 0.8f, 0.5f);
    boxes.push_back(testing::Box(scale * lo + at, scale * hi + at));
  }
  return testing::Concat(boxes);
}

// Every box turned about Y by its own angle about its centre and moved by its own offset
// (× scale): the same per-part motion for every column, whatever its scale.
Vertices Posed(const Mesh& rest, float scale, float phase) {
  Vertices v = rest.vertices;
  for (int k = 0; k < kBoxes; ++k) {
    const Eigen::Matrix3f r =
        Eigen::AngleAxisf(phase * (0.3f + 0.4f * k), Eigen::Vector3f::UnitY()).toRotationMatrix();
    const Eigen::Vector3f offset = scale * phase * Eigen::Vector3f(0.1f * k, 0.05f, -0.02f * k);
    const Eigen::Vector3f centre = v.middleRows(8 * k, 8).colwise().mean().transpose();
    for (int i = 8 * k; i < 8 * k + 8; ++i) {
      v.row(i) = (r * (v.row(i).transpose() - centre) + centre + offset).transpose();
    }
  }
  return v;
}

std::string ColumnParts() {
  std::string text;
  for (int k = 0; k < kBoxes; ++k) {
    for (int i = 0; i < 8; ++i) text += std::to_string(k) + "\n";
  }
  return text;
}

// Characters A (scale 1), B (scale 1.5) and C (scale 0.7), each posed by the same part
// motions; cases A→B, B→C, C→A in group "g/humanoid", all with parts files, and one case
// A→B without them.
class PartSet : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = testing::FreshTestDir();
    const struct {
      const char* name;
      float scale;
    } characters[] = {{"A", 1.0f}, {"B", 1.5f}, {"C", 0.7f}};
    for (const auto& c : characters) {
      const Mesh rest = Column(c.scale, Eigen::Vector3f(c.scale, 0.2f, -1));
      ASSERT_TRUE(WriteMesh(dir_ / (std::string(c.name) + ".obj"), rest).ok());
      for (int frame = 0; frame < 3; ++frame) {
        const Mesh posed{Posed(rest, c.scale, 0.5f * frame + 0.5f), rest.faces};
        ASSERT_TRUE(
            WriteMesh(dir_ / (std::string(c.name) + std::to_string(frame) + ".obj"), posed).ok());
      }
      std::ofstream(dir_ / (std::string(c.name) + ".txt")) << ColumnParts();
    }
    const auto line = [](const char* id, const char* s, const char* t, bool parts) {
      std::string l = std::string("{\"id\": \"") + id +
                      "\", \"group\": \"g/humanoid\", \"source_rest\": \"" + s +
                      ".obj\", \"source_posed\": \"" + s + "1.obj\", \"target_rest\": \"" + t +
                      ".obj\", \"target_posed\": \"" + t + "1.obj\"";
      if (parts) {
        l += std::string(", \"source_parts\": \"") + s + ".txt\", \"target_parts\": \"" + t +
             ".txt\"";
      }
      return l + "}\n";
    };
    std::ofstream(dir_ / "manifest.jsonl")
        << line("ab", "A", "B", true) << line("bc", "B", "C", true) << line("ca", "C", "A", true);
    std::ofstream(dir_ / "unlabelled.jsonl") << line("ab", "A", "B", false);
    auto cases = ReadManifest(dir_ / "manifest.jsonl");
    ASSERT_TRUE(cases.ok()) << cases.status();
    cases_ = *std::move(cases);
  }

  fs::path dir_;
  std::vector<EvalCase> cases_;
};

TEST_F(PartSet, OracleTransfersExactPerPartMotionExactly) {
  auto oracle = MakeOraclePredictor({});
  ASSERT_TRUE(oracle.ok()) << oracle.status();
  EXPECT_EQ((*oracle)->name(), "oracle");
  auto report = RunEvaluation(cases_, **oracle);
  ASSERT_TRUE(report.ok()) << report.status();
  for (const CaseResult& c : report->cases) EXPECT_LT(c.metrics.mve_percent, 1e-3) << c.id;
  ASSERT_TRUE(report->overall.parts.has_value());
  EXPECT_DOUBLE_EQ(report->overall.parts->pred_to_gt, 1.0);
  EXPECT_EQ(report->overall.parts_used->min, kBoxes);
}

TEST_F(PartSet, OracleWithoutPartsNamesTheCaseAndFindsIdenticalLibraryMeshes) {
  auto unlabelled = ReadManifest(dir_ / "unlabelled.jsonl");
  ASSERT_TRUE(unlabelled.ok());
  auto oracle = MakeOraclePredictor({});
  ASSERT_TRUE(oracle.ok());
  auto failed = RunEvaluation(*unlabelled, **oracle);
  ASSERT_FALSE(failed.ok());
  EXPECT_THAT(failed.status().message(), HasSubstr("case ab: target rest "));
  EXPECT_THAT(failed.status().message(), HasSubstr("no target_parts and no parts library"));

  auto with_library = MakeOraclePredictor({}, dir_ / "manifest.jsonl");
  ASSERT_TRUE(with_library.ok()) << with_library.status();
  auto report = RunEvaluation(*unlabelled, **with_library);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_LT(report->overall.mve_percent, 1e-3);
}

TEST_F(PartSet, NearestPartsLeavesTheQueryOutAndRecoversSharedLayouts) {
  auto nn = MakeNearestPartsPredictor(dir_ / "manifest.jsonl", {});
  ASSERT_TRUE(nn.ok()) << nn.status();
  auto report = RunEvaluation(cases_, **nn);
  ASSERT_TRUE(report.ok()) << report.status();
  // The other two columns label every box right, so the transfer is the oracle's.
  EXPECT_LT(report->overall.mve_percent, 1e-3);
  EXPECT_DOUBLE_EQ(report->overall.parts->pred_to_gt, 1.0);

  // A library of A alone has nobody to vote for A.
  std::ofstream(dir_ / "only_a.jsonl")
      << "{\"id\": \"aa\", \"group\": \"g/humanoid\", \"source_rest\": \"A.obj\", "
         "\"source_posed\": \"A1.obj\", \"target_rest\": \"A.obj\", \"target_posed\": "
         "\"A1.obj\", \"source_parts\": \"A.txt\", \"target_parts\": \"A.txt\"}\n";
  auto lonely = MakeNearestPartsPredictor(dir_ / "only_a.jsonl", {});
  ASSERT_TRUE(lonely.ok()) << lonely.status();
  auto failed = RunEvaluation(cases_, **lonely);
  ASSERT_FALSE(failed.ok());
  EXPECT_THAT(failed.status().message(), HasSubstr("no character of family \"humanoid\""));
}

TEST_F(PartSet, TemporalFilterSmoothsWithinAStreamAndRestartsWithIt) {
  auto plain = MakeOraclePredictor({});
  auto filtered = MakeOraclePredictor({.smooth_steps = 0, .temporal_smoothing = 0.5f});
  ASSERT_TRUE(plain.ok() && filtered.ok());
  EXPECT_EQ((*filtered)->name(), "oracle+filter0.5");
  const EvalCase& c = cases_[0];
  auto source = ReadMesh(c.source_rest);
  auto target = ReadMesh(c.target_rest);
  ASSERT_TRUE(source.ok() && target.ok());
  std::vector<Vertices> frames;
  for (int f = 0; f < 3; ++f) {
    auto frame = ReadMesh(dir_ / ("A" + std::to_string(f) + ".obj"));
    ASSERT_TRUE(frame.ok());
    frames.push_back(frame->vertices);
  }
  const auto predict = [&](Predictor& p, const Vertices& frame) {
    auto out = p.Predict(PredictionRequest{c, *source, frame, *target});
    EXPECT_TRUE(out.ok()) << out.status();
    return out.ok() ? out->target_posed : Vertices();
  };
  (*filtered)->BeginStream();
  EXPECT_TRUE(predict(**filtered, frames[0]).isApprox(predict(**plain, frames[0])));
  EXPECT_FALSE(predict(**filtered, frames[1]).isApprox(predict(**plain, frames[1]), 1e-4f));
  (*filtered)->BeginStream();
  EXPECT_TRUE(predict(**filtered, frames[2]).isApprox(predict(**plain, frames[2])));
}

TEST_F(PartSet, SelfFitFollowsAGlobalRigidMotionWhateverTheParts) {
  // Ground truth = the target turned and moved as a whole: every part's own fit is
  // that motion, so self-fit reproduces it with any parts (here the tiny test model's).
  auto read = ReadMesh(dir_ / "B.obj");
  ASSERT_TRUE(read.ok()) << read.status();
  const Mesh& b = *read;
  const Eigen::Matrix3f r =
      Eigen::AngleAxisf(0.6f, Eigen::Vector3f(1, 2, 0.5f).normalized()).toRotationMatrix();
  Mesh moved = b;
  for (int i = 0; i < b.num_vertices(); ++i) {
    moved.vertices.row(i) =
        (r * b.vertices.row(i).transpose()).transpose() + Eigen::RowVector3f(0.3f, -0.2f, 0.1f);
  }
  ASSERT_TRUE(WriteMesh(dir_ / "B1.obj", moved).ok());
  auto self_fit = MakeSelfFitPredictor(testing::RepoDir() / "models/tiny/model.safetensors", {});
  ASSERT_TRUE(self_fit.ok()) << self_fit.status();
  EXPECT_THAT((*self_fit)->name(), HasSubstr("self-fit:"));
  auto report = RunEvaluation(std::vector<EvalCase>{cases_[0]}, **self_fit);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_LT(report->overall.mve_percent, 1e-3);
  ASSERT_EQ(report->characters.size(), 1u);  // target parts only
  EXPECT_THAT(report->characters[0].rest_mesh, HasSubstr("B.obj"));
}

TEST(PartPredictorOptionsTest, BadOptionsAreRejected) {
  EXPECT_FALSE(MakeOraclePredictor({.smooth_steps = -1, .temporal_smoothing = 0}).ok());
  EXPECT_FALSE(MakeOraclePredictor({.smooth_steps = 0, .temporal_smoothing = 0.99f}).ok());
  EXPECT_FALSE(MakeNearestPartsPredictor("/nonexistent/manifest.jsonl", {}).ok());
}

// The numbers docs/evaluation.md reports for the oracle on ../shared/eval/dev.
TEST(DevSetPartBaselinesTest, OracleMatchesTheDocumentedPerGroupMve) {
  RIGLESS_REQUIRE_SHARED();
  auto cases = ReadManifest(*testing::SharedDir() / "eval/dev/manifest.jsonl");
  ASSERT_TRUE(cases.ok()) << cases.status();
  auto oracle = MakeOraclePredictor({});
  ASSERT_TRUE(oracle.ok());
  auto report = RunEvaluation(*cases, **oracle);
  ASSERT_TRUE(report.ok()) << report.status();
  const std::map<std::string, double> expected = {
      {"same-skeleton/humanoid", 1.696}, {"same-skeleton/quadruped", 5.408},
      {"same-skeleton/fish", 4.894},     {"proportions/humanoid", 2.757},
      {"proportions/quadruped", 4.443},  {"approx/quadruped", 5.827}};
  for (const GroupSummary& g : report->groups) {
    ASSERT_EQ(expected.count(g.group), 1u) << g.group;
    EXPECT_NEAR(g.mve_percent, expected.at(g.group), 0.002) << g.group;
  }
}

TEST(DevSetPartBaselinesTest, NearestPartsOnFishLeavesEachFishOut) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path manifest = *testing::SharedDir() / "eval/dev/manifest.jsonl";
  auto cases = ReadManifest(manifest);
  ASSERT_TRUE(cases.ok()) << cases.status();
  auto nn = MakeNearestPartsPredictor(manifest, {});
  ASSERT_TRUE(nn.ok()) << nn.status();
  EvalOptions options;
  options.group_prefix = "same-skeleton/fish";
  auto report = RunEvaluation(*cases, **nn, options);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_NEAR(report->overall.mve_percent, 7.200, 0.01);
  EXPECT_NEAR(report->overall.edge_error, 0.098, 0.002);
  EXPECT_LT(report->overall.parts->pred_to_gt, 1.0);  // a fish cannot copy its own labels
}

TEST(DevSeqTest, OracleFindsPartsOfClipMeshesInTheDevLibrary) {
  RIGLESS_REQUIRE_SHARED();
  auto clips = ReadSequenceManifest(*testing::SharedDir() / "eval/dev-seq/manifest.jsonl");
  ASSERT_TRUE(clips.ok()) << clips.status();
  auto oracle = MakeOraclePredictor({}, *testing::SharedDir() / "eval/dev/manifest.jsonl");
  ASSERT_TRUE(oracle.ok()) << oracle.status();
  SequenceOptions options;
  options.group_prefix = "sequence/fish";
  auto report = RunSequenceEvaluation(*clips, **oracle, options);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_LT(report->overall.mve_percent, 2.0);
  ASSERT_TRUE(report->overall.jitter_ratio.has_value());
  EXPECT_NEAR(*report->overall.jitter_ratio, 1.0, 0.1);
}

}  // namespace
}  // namespace rigless
