#include "core/retarget/retargeter.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "core/skinning/rotation.h"
#include "tests/testing/shared_assets.h"
#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

std::shared_ptr<const PoseTransferNetwork> TinyNetwork() {
  static const std::shared_ptr<const PoseTransferNetwork> network = [] {
    absl::StatusOr<PoseTransferNetwork> loaded =
        PoseTransferNetwork::Load(testing::RepoDir() / "models/tiny/model.safetensors");
    EXPECT_TRUE(loaded.ok()) << loaded.status();
    return std::make_shared<const PoseTransferNetwork>(*std::move(loaded));
  }();
  return network;
}

std::unique_ptr<Retargeter> MakeRetargeter(RetargeterOptions options = {}) {
  absl::StatusOr<std::unique_ptr<Retargeter>> r = Retargeter::Create(TinyNetwork(), options);
  EXPECT_TRUE(r.ok()) << r.status();
  return *std::move(r);
}

// Two stick figures of different detail (both within the model's budget), prepared by one
// retargeter: the pair most tests transfer between.
struct StickFigurePair {
  std::unique_ptr<Retargeter> retargeter = MakeRetargeter();
  Mesh source = testing::StickFigure(1);
  Mesh target = testing::StickFigure(2);
  absl::StatusOr<std::shared_ptr<const PreparedMesh>> s = retargeter->PrepareMesh(source, "source");
  absl::StatusOr<std::shared_ptr<const PreparedMesh>> t = retargeter->PrepareMesh(target, "target");
};

RetargeterOptions WithBudget(int faces) {
  RetargeterOptions options;
  options.proxy_max_faces = faces;
  return options;
}

float Height(const Mesh& m) { return m.vertices.col(1).maxCoeff() - m.vertices.col(1).minCoeff(); }

TEST(RetargeterTest, PreparedMeshHasWeightsForEveryOriginalVertex) {
  auto retargeter = MakeRetargeter(WithBudget(300));
  const Mesh mesh = testing::StickFigure(2);
  ASSERT_GT(mesh.num_faces(), 300);
  absl::StatusOr<std::shared_ptr<const PreparedMesh>> prepared =
      retargeter->PrepareMesh(mesh, "stick figure");
  ASSERT_TRUE(prepared.ok()) << prepared.status();
  const PreparedMesh& p = **prepared;
  EXPECT_FALSE(p.proxy.identity);
  EXPECT_LE(p.proxy.mesh.num_faces(), 300 + 7 * 8);
  ASSERT_EQ(p.weights.num_vertices(), mesh.num_vertices());
  for (int i = 0; i < p.weights.num_vertices(); ++i) {
    ASSERT_NEAR(p.weights.weights.row(i).sum(), 1.0f, 1e-5f) << "vertex " << i;
    ASSERT_GE(p.weights.weights.row(i).minCoeff(), 0.0f) << "vertex " << i;
  }
  EXPECT_EQ(p.PartIds().size(), static_cast<size_t>(mesh.num_vertices()));
  EXPECT_EQ(p.centres.rows(), TinyNetwork()->num_parts());
  EXPECT_GT(p.ByteSize(), static_cast<size_t>(mesh.num_vertices()) * 8 * 8);
}

TEST(RetargeterTest, RestFrameGivesTheTargetRestUnderTheAnalyticBaseline) {
  auto retargeter = MakeRetargeter();
  const Mesh source = testing::StickFigure(2);
  Mesh target = testing::StickFigure(1);
  target.vertices *= 3.0f;  // other units and resolution
  auto s = retargeter->PrepareMesh(source, "source");
  auto t = retargeter->PrepareMesh(target, "target");
  ASSERT_TRUE(s.ok() && t.ok());
  absl::StatusOr<Vertices> out =
      retargeter->RetargetFrame(**s, source.vertices, **t, {.use_decoder = false});
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_LT((*out - target.vertices).cwiseAbs().maxCoeff(), 1e-4f * Height(target));
}

TEST(RetargeterTest, OutputKeepsTheTargetOrderAndUnitsThroughAProxy) {
  auto retargeter = MakeRetargeter(WithBudget(200));
  const Mesh source = testing::StickFigure(2);
  Mesh target = testing::StickFigure(2);
  target.vertices *= 100.0f;
  auto s = retargeter->PrepareMesh(source, "source");
  auto t = retargeter->PrepareMesh(target, "target");
  ASSERT_TRUE(s.ok() && t.ok());
  ASSERT_FALSE((*t)->proxy.identity);
  FrameTimings timings;
  absl::StatusOr<Vertices> out =
      retargeter->RetargetFrame(**s, testing::BendUpperHalf(source, 0.6f), **t, {}, &timings);
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->rows(), target.num_vertices());
  EXPECT_TRUE(out->allFinite());
  // Moved, but stays a figure of the target's size.
  const float h = Height(target);
  const float moved = (*out - target.vertices).rowwise().norm().maxCoeff();
  EXPECT_GT(moved, 1e-3f * h);
  EXPECT_LT(moved, 2.0f * h);
  EXPECT_GT(timings.encoder, 0.0);
  EXPECT_GT(timings.lbs, 0.0);
}

// The two halves a transforms stream uses give RetargetFrame's result to the bit: the part
// motion the server would send, applied where the client has the target.
TEST(RetargeterTest, PoseTargetOfPartMotionIsRetargetFrame) {
  const StickFigurePair pair;
  const auto& [retargeter, source, target, s, t] = pair;
  ASSERT_TRUE(s.ok() && t.ok());
  const Vertices posed = testing::BendUpperHalf(source, 0.6f);
  for (const bool use_decoder : {true, false}) {
    const FrameOptions options{.use_decoder = use_decoder};
    absl::StatusOr<Vertices> whole = retargeter->RetargetFrame(**s, posed, **t, options);
    absl::StatusOr<PartTransforms> motion = retargeter->PartMotion(**s, posed, **t, options);
    ASSERT_TRUE(whole.ok() && motion.ok()) << whole.status() << motion.status();
    EXPECT_EQ(motion->num_parts(), (*t)->centres.rows());
    absl::StatusOr<Vertices> halves = Retargeter::PoseTarget(**t, *motion);
    ASSERT_TRUE(halves.ok()) << halves.status();
    EXPECT_EQ(*halves, *whole) << "decoder " << use_decoder;
  }
  // The wrong number of transforms for this target is refused, not read past.
  absl::StatusOr<Vertices> wrong = Retargeter::PoseTarget(
      **t, PartTransforms::Identity(static_cast<int>((*t)->centres.rows()) + 1));
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument) << wrong.status();
}

TEST(RetargeterTest, AgreesWithTheReferenceTransferWhenNoProxyIsNeeded) {
  const StickFigurePair pair;
  const auto& [retargeter, source, target, s, t] = pair;
  ASSERT_TRUE(s.ok() && t.ok());
  ASSERT_TRUE((*s)->proxy.identity && (*t)->proxy.identity);
  const Vertices posed = testing::BendUpperHalf(source, 0.8f);
  absl::StatusOr<Vertices> fast = retargeter->RetargetFrame(**s, posed, **t);
  ASSERT_TRUE(fast.ok()) << fast.status();

  const Normalization ns = (*s)->normalization, nt = (*t)->normalization;
  auto src = MakeNetworkMesh(Normalize(source.vertices, ns), source.faces);
  auto src_posed = MakeNetworkMesh(Normalize(posed, ns), source.faces);
  auto tgt = MakeNetworkMesh(Normalize(target.vertices, nt), target.faces);
  ASSERT_TRUE(src.ok() && src_posed.ok() && tgt.ok());
  absl::StatusOr<PoseTransferTrace> trace =
      TransferPoseTrace(*TinyNetwork(), *src, *src_posed, *tgt);
  ASSERT_TRUE(trace.ok()) << trace.status();
  // Every cached stage equals the reference computed from scratch...
  EXPECT_LT(((*t)->proxy_weights - trace->target_weights).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_LT(((*t)->centres - trace->target_centres).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_LT(((*s)->rest_codes - trace->source_rest_codes).cwiseAbs().maxCoeff(), 1e-5f);
  EXPECT_LT(((*t)->rest_codes - trace->target_rest_codes).cwiseAbs().maxCoeff(), 1e-5f);
  // ...and the frame's output is the reference LBS with the same top-k weights
  // (the untrained tiny model spreads W over many parts, so top-k itself is
  // compared with all K in core/skinning/articulation_test.cc instead).
  DenseWeights topk = DenseWeights::Zero(target.num_vertices(), TinyNetwork()->num_parts());
  const SparseWeights& sparse = (*t)->weights;
  for (int i = 0; i < sparse.num_vertices(); ++i) {
    for (int j = 0; j < sparse.influences(); ++j)
      topk(i, sparse.parts(i, j)) = sparse.weights(i, j);
  }
  absl::StatusOr<PartTransforms> decoded = DecodePartTransforms(trace->decoder.transforms);
  ASSERT_TRUE(decoded.ok());
  absl::StatusOr<Vertices> reference =
      LbsReference(Normalize(target.vertices, nt), topk, trace->target_centres, *decoded);
  ASSERT_TRUE(reference.ok());
  EXPECT_LT((*fast - Denormalize(*reference, nt)).cwiseAbs().maxCoeff(), 1e-4f * Height(target));
}

TEST(RetargeterTest, DecoderChangesTheAnalyticResult) {
  auto retargeter = MakeRetargeter();
  const Mesh mesh = testing::StickFigure(1);
  auto s = retargeter->PrepareMesh(mesh, "source");
  ASSERT_TRUE(s.ok());
  const Vertices posed = testing::BendUpperHalf(mesh, 0.7f);
  auto with = retargeter->RetargetFrame(**s, posed, **s, {.use_decoder = true});
  auto without = retargeter->RetargetFrame(**s, posed, **s, {.use_decoder = false});
  ASSERT_TRUE(with.ok() && without.ok());
  EXPECT_GT((*with - *without).cwiseAbs().maxCoeff(), 1e-6f);
}

TEST(RetargeterTest, RejectsBadFramesAndMeshesWithNamedErrors) {
  auto retargeter = MakeRetargeter();
  const Mesh mesh = testing::StickFigure(1);
  auto s = retargeter->PrepareMesh(mesh, "walk source");
  ASSERT_TRUE(s.ok());
  Vertices short_frame = mesh.vertices.topRows(mesh.num_vertices() - 1);
  absl::Status st = retargeter->RetargetFrame(**s, short_frame, **s).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("walk source"), std::string_view::npos) << st;
  EXPECT_NE(st.message().find(std::to_string(mesh.num_vertices() - 1)), std::string_view::npos);

  Vertices nan_frame = mesh.vertices;
  nan_frame(17, 1) = std::nanf("");
  st = retargeter->RetargetFrame(**s, nan_frame, **s).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("vertex 17"), std::string_view::npos) << st;

  // Past the bound of rest meshes (MeshLimits::max_abs_coordinate) a frame is refused too:
  // a 1e31 coordinate used to come back as a target vertex at 5e30.
  Vertices far_frame = mesh.vertices;
  far_frame(5, 0) = 1e31f;
  st = retargeter->RetargetFrame(**s, far_frame, **s).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("walk source: vertex 5 has x coordinate 1e+31"),
            std::string_view::npos)
      << st;
  EXPECT_NE(st.message().find("max_abs_coordinate"), std::string_view::npos) << st;

  Mesh flat = mesh;
  flat.vertices.col(1).setZero();
  st = retargeter->PrepareMesh(flat, "flat target").status();
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("flat target"), std::string_view::npos) << st;

  RetargeterOptions too_many;
  too_many.lbs_top_k = 9;
  EXPECT_FALSE(Retargeter::Create(TinyNetwork(), too_many).ok());
  EXPECT_FALSE(Retargeter::Create(nullptr).ok());
}

// PrepareControl: a check that fails stops the preparation with its status, between
// stages; without one (or with one that passes) nothing changes.
TEST(RetargeterTest, PrepareMeshStopsWhenItsControlSaysSo) {
  auto retargeter = MakeRetargeter();
  const Mesh mesh = testing::StickFigure(1);
  int checks = 0;
  const PrepareControl counting{[&checks] {
    ++checks;
    return absl::OkStatus();
  }};
  ASSERT_TRUE(retargeter->PrepareMesh(mesh, "counted", counting).ok());
  EXPECT_GE(checks, 8) << "the control is polled between the stages";
  for (const int stop_at : {1, 3, checks}) {
    int seen = 0;
    const PrepareControl stopping{[&seen, stop_at] {
      return ++seen >= stop_at ? absl::CancelledError("the caller has gone") : absl::OkStatus();
    }};
    const absl::Status st = retargeter->PrepareMesh(mesh, "stopped", stopping).status();
    EXPECT_TRUE(absl::IsCancelled(st)) << stop_at << ": " << st;
    EXPECT_EQ(seen, stop_at) << "no stage ran after the stop";
  }
}

}  // namespace
}  // namespace rigless
