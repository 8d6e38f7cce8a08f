#include "core/eval/sequence.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/eval/model_predictor.h"
#include "core/io/mesh_io.h"
#include "tests/testing/shared_assets.h"
#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

TEST(SequenceManifestTest, ParsesClipsAndResolvesFolders) {
  const char* text =
      R"({"id": "seq/a-b/walk", "group": "sequence/humanoid", "source_rest": "m/A.obj", )"
      R"("target_rest": "m/B.obj", "source_frames": "f/a", "target_frames": "f/b", )"
      R"("fps": 30, "frames": 33, "meta": {"clip": "walk"}})";
  auto clips = ParseSequenceManifest(text, "/sets/seq", "seq.jsonl");
  ASSERT_TRUE(clips.ok()) << clips.status();
  ASSERT_EQ(clips->size(), 1u);
  const SequenceCase& c = (*clips)[0];
  EXPECT_EQ(c.source_frames, "/sets/seq/f/a");
  EXPECT_EQ(c.frames, 33);
  EXPECT_EQ(c.fps, 30);
  EXPECT_FALSE(c.source_parts.has_value());
  EXPECT_EQ(SequenceFramePath(c.target_frames, 7), "/sets/seq/f/b/frame_0007.obj");
  const EvalCase frame = SequenceFrameCase(c, 12);
  EXPECT_EQ(frame.id, "seq/a-b/walk/frame_0012");
  EXPECT_EQ(frame.source_posed, "/sets/seq/f/a/frame_0012.obj");
  EXPECT_EQ(frame.target_posed, "/sets/seq/f/b/frame_0012.obj");
  EXPECT_EQ(frame.target_rest, "/sets/seq/m/B.obj");
}

TEST(SequenceManifestTest, BadFieldsNameTheLine) {
  const std::string ok = R"({"id": "x", "group": "g", "source_rest": "a", "target_rest": "b", )"
                         R"("source_frames": "c", "target_frames": "d", "frames": 3)";
  EXPECT_THAT(ParseSequenceManifest(ok + R"(, "fps": -1})", "/", "s").status().message(),
              HasSubstr("s:1: field \"fps\" must be a number > 0"));
  EXPECT_THAT(
      ParseSequenceManifest(R"({"id": "x", "group": "g", "source_rest": "a", "target_rest": "b", )"
                            R"("source_frames": "c", "target_frames": "d", "frames": 2})",
                            "/", "s")
          .status()
          .message(),
      HasSubstr("\"frames\" must be an integer >= 3"));
  EXPECT_THAT(ParseSequenceManifest(R"({"id": "x", "group": "g", "source_rest": "a", )"
                                    R"("target_rest": "b", "frames": 5, "target_frames": "d"})",
                                    "/", "s")
                  .status()
                  .message(),
              HasSubstr("missing required field \"source_frames\""));
  EXPECT_THAT(ParseSequenceManifest(ok + "}\n" + ok + "}", "/", "s").status().message(),
              HasSubstr("s:2: duplicate id \"x\""));
}

// A clip of 5 frames: source A = a box moving along x with x = 0.1 t², target B = a
// taller box (h = 2) at x = 0.2 t².
class ClipSet : public ::testing::Test {
 protected:
  static constexpr int kFrames = 5;
  static float TargetX(int t) { return 0.2f * t * t; }

  void SetUp() override {
    dir_ = testing::FreshTestDir();
    fs::create_directories(dir_ / "f/a");
    fs::create_directories(dir_ / "f/b");
    const Mesh a = testing::Box({0, 0, 0}, {1, 1, 1});
    const Mesh b = testing::Box({0, 0, 0}, {1, 2, 1});
    ASSERT_TRUE(WriteMesh(dir_ / "A.obj", a).ok());
    ASSERT_TRUE(WriteMesh(dir_ / "B.obj", b).ok());
    for (int t = 0; t < kFrames; ++t) {
      Mesh pa = a, pb = b;
      pa.vertices.col(0).array() += 0.1f * t * t;
      pb.vertices.col(0).array() += TargetX(t);
      ASSERT_TRUE(WriteMesh(SequenceFramePath(dir_ / "f/a", t), pa).ok());
      ASSERT_TRUE(WriteMesh(SequenceFramePath(dir_ / "f/b", t), pb).ok());
    }
    std::ofstream(dir_ / "seq.jsonl")
        << R"({"id": "s/ab", "group": "sequence/x", "source_rest": "A.obj", )"
           R"("target_rest": "B.obj", "source_frames": "f/a", "target_frames": "f/b", )"
           R"("fps": 30, "frames": 5})"
        << "\n";
    auto clips = ReadSequenceManifest(dir_ / "seq.jsonl");
    ASSERT_TRUE(clips.ok()) << clips.status();
    clips_ = *std::move(clips);
  }

  fs::path dir_;
  std::vector<SequenceCase> clips_;
};

TEST_F(ClipSet, IdentityScoresTheMotionItMisses) {
  auto report = RunSequenceEvaluation(clips_, *MakeIdentityPredictor());
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->cases.size(), 1u);
  const SequenceCaseResult& c = report->cases[0];
  EXPECT_EQ(c.frames, kFrames);
  EXPECT_DOUBLE_EQ(c.height, 2.0);
  // MVE: mean over frames of 0.2 t² / 2 × 100 = 10 · (0 + 1 + 4 + 9 + 16) / 5 = 60.
  EXPECT_NEAR(c.mve_percent, 60.0, 1e-4);
  // The truth accelerates by 0.4 every frame; the identity by 0: error 0.4 / 2 × 100 = 20.
  EXPECT_NEAR(c.motion.acceleration_error_percent, 20.0, 1e-4);
  ASSERT_TRUE(c.motion.jitter_ratio.has_value());
  EXPECT_EQ(*c.motion.jitter_ratio, 0.0);
  EXPECT_EQ(report->overall.frames, kFrames);
  EXPECT_NEAR(report->overall.mve_percent, 60.0, 1e-4);
  EXPECT_THAT(FormatSequenceTable(*report), HasSubstr("| sequence/x |     1 |      5 |"));
  const nlohmann::json json = nlohmann::json::parse(SequenceReportToJson(*report));
  EXPECT_EQ(json["cases"][0]["id"], "s/ab");
  EXPECT_NEAR(json["overall"]["acceleration_error_percent"].get<double>(), 20.0, 1e-4);
  EXPECT_TRUE(json["overall"]["parts_used"].is_null());
}

TEST_F(ClipSet, PerfectPredictionsFromAFolderScoreZeroAndJitterOne) {
  fs::create_directories(dir_ / "pred");
  for (int t = 0; t < kFrames; ++t) {
    auto truth = ReadMesh(SequenceFramePath(dir_ / "f/b", t));
    ASSERT_TRUE(truth.ok());
    ASSERT_TRUE(
        WriteMesh(dir_ / "pred" / PredictionFileName(SequenceFrameCase(clips_[0], t).id), *truth)
            .ok());
  }
  auto report = RunSequenceEvaluation(clips_, *MakePredictionsFolderPredictor(dir_ / "pred"));
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_NEAR(report->overall.mve_percent, 0.0, 1e-6);
  EXPECT_NEAR(report->overall.acceleration_error_percent, 0.0, 1e-6);
  EXPECT_NEAR(*report->overall.jitter_ratio, 1.0, 1e-5);
}

// Counts streams and frames.
class StreamCounter : public Predictor {
 public:
  std::string name() const override { return "counter"; }
  void BeginStream() override {
    ++streams;
    frames_in_stream = 0;
  }
  absl::StatusOr<Prediction> Predict(const PredictionRequest& request) override {
    ++frames_in_stream;
    Prediction p;
    p.target_posed = request.target_rest.vertices;
    p.target_rest_parts = std::vector<int32_t>(request.target_rest.num_vertices(), 4);
    return p;
  }
  int streams = 0;
  int frames_in_stream = 0;
};

TEST_F(ClipSet, EachClipIsOneStreamAndPartsUsedComeFromItsFirstFrame) {
  std::vector<SequenceCase> two = {clips_[0], clips_[0]};
  two[1].id = "s/ab2";
  StreamCounter counter;
  auto report = RunSequenceEvaluation(two, counter);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(counter.streams, 2);
  EXPECT_EQ(counter.frames_in_stream, kFrames);
  ASSERT_EQ(report->characters.size(), 1u);  // B once per group
  EXPECT_EQ(report->characters[0].parts_used, 1);
  EXPECT_THAT(FormatSequenceTable(*report), HasSubstr("1.0 (1-1)"));
}

TEST_F(ClipSet, MissingFramesAreCountedBeforeAnyPrediction) {
  fs::remove(SequenceFramePath(dir_ / "f/b", 3));
  fs::remove(SequenceFramePath(dir_ / "f/a", 4));
  StreamCounter counter;
  auto report = RunSequenceEvaluation(clips_, counter);
  ASSERT_FALSE(report.ok());
  EXPECT_EQ(report.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(report.status().message(), HasSubstr("2 frame files of the clips are missing"));
  EXPECT_THAT(report.status().message(), HasSubstr("frame_0004.obj"));
  EXPECT_EQ(counter.streams, 0);
}

TEST_F(ClipSet, AFrameWithTheWrongVertexCountNamesClipAndFile) {
  ASSERT_TRUE(WriteMesh(SequenceFramePath(dir_ / "f/b", 2),
                        testing::Triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0}))
                  .ok());
  auto report = RunSequenceEvaluation(clips_, *MakeIdentityPredictor());
  ASSERT_FALSE(report.ok());
  EXPECT_THAT(report.status().message(), HasSubstr("clip s/ab: "));
  EXPECT_THAT(report.status().message(), HasSubstr("frame_0002.obj has 3 vertices"));
}

// dev-seq: the identity's MVE of a clip is the clip's mean target displacement.
TEST(DevSeqTest, IdentityMveIsTheMeanTargetDisplacement) {
  RIGLESS_REQUIRE_SHARED();
  auto clips = ReadSequenceManifest(*testing::SharedDir() / "eval/dev-seq/manifest.jsonl");
  ASSERT_TRUE(clips.ok()) << clips.status();
  auto report = RunSequenceEvaluation(*clips, *MakeIdentityPredictor());
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->cases.size(), clips->size());
  for (size_t i = 0; i < clips->size(); ++i) {
    const nlohmann::json meta = nlohmann::json::parse((*clips)[i].meta_json);
    EXPECT_NEAR(report->cases[i].mve_percent, 100.0 * meta["mean_target_disp"].get<double>(), 0.01)
        << (*clips)[i].id;
    EXPECT_GT(report->cases[i].motion.mean_truth_acceleration, 0.0);
  }
}

// The model predictor prepares a rest mesh once per path, not once per frame.
TEST(PreparedMeshCacheTest, PreparesEachPathOnce) {
  auto cache = PreparedMeshCache::Load(testing::RepoDir() / "models/tiny/model.safetensors");
  ASSERT_TRUE(cache.ok()) << cache.status();
  const Mesh box = testing::Box({0, 0, 0}, {1, 2, 1});
  auto first = cache->Get("m/box.obj", box, "target rest");
  auto again = cache->Get("m/box.obj", box, "target rest");
  auto other = cache->Get("m/other.obj", box, "target rest");
  ASSERT_TRUE(first.ok() && again.ok() && other.ok()) << first.status();
  EXPECT_EQ(first->get(), again->get());
  EXPECT_NE(first->get(), other->get());
}

// The model on clips: smoothing the part transforms lowers jitter; the model alone is as
// smooth as the ground truth.
TEST(DevSeqTest, TemporalFilterLowersTheModelsJitter) {
  RIGLESS_REQUIRE_SHARED();
  auto clips = ReadSequenceManifest(*testing::SharedDir() / "eval/dev-seq/manifest.jsonl");
  ASSERT_TRUE(clips.ok()) << clips.status();
  const fs::path weights = testing::RepoDir() / "models/default/model.safetensors";
  SequenceOptions options;
  options.group_prefix = "sequence/humanoid";
  auto plain = MakeModelPredictor(weights, {});
  auto filtered = MakeModelPredictor(weights, {.temporal_smoothing = 0.6f});
  ASSERT_TRUE(plain.ok() && filtered.ok());
  auto a = RunSequenceEvaluation(*clips, **plain, options);
  auto b = RunSequenceEvaluation(*clips, **filtered, options);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_TRUE(a->overall.jitter_ratio && b->overall.jitter_ratio);
  EXPECT_LT(*b->overall.jitter_ratio, *a->overall.jitter_ratio);
  // The shipped model does not shake on its own (models/default/README.md: jitter ratio 0.99
  // on these clips; the previous default's was 2.02): inside 0.8-1.25 without any filter.
  // The filter then only lags (acceleration error up, not down), so it is off by default.
  EXPECT_GT(*a->overall.jitter_ratio, 0.8);
  EXPECT_LT(*a->overall.jitter_ratio, 1.25);
}

}  // namespace
}  // namespace rigless
