// C++ inference (core/model) against PyTorch golden files (rigless_train.golden), written at
// test time by generate_goldens.py (CTest fixture parity_goldens) into $RIGLESS_PARITY_DIR.
//
// Per case: (1) C++ preprocessing (ReadMesh, normalisation, features, graph) reproduces the
// golden inputs; (2) the network run on the golden features and edges reproduces every
// intermediate and the output; (3) the analytic T^s and the decoder, each fed the golden
// inputs of its stage, reproduce the golden stage outputs. Tolerances: 1e-4 absolute in the
// normalised frame (docs/weights-format.md), relative to the magnitude for trunk features.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/io/mesh_io.h"
#include "core/model/network.h"
#include "core/model/safetensors.h"
#include "core/model/transfer.h"
#include "core/preprocess/normalize.h"
#include "core/skinning/rigid_fit.h"
#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

constexpr float kTolerance = 1e-4f;

struct Case {
  std::string name;
  std::string weights;
  std::string golden;
};

std::vector<Case> LoadCases() {
  const char* dir = std::getenv("RIGLESS_PARITY_DIR");
  if (dir == nullptr) return {};
  std::ifstream in(std::filesystem::path(dir) / "cases.json");
  if (!in) return {};
  std::vector<Case> cases;
  for (const auto& c : nlohmann::json::parse(in)) {
    cases.push_back({c["name"], c["weights"], c["golden"]});
  }
  return cases;
}

float MaxAbs(const RowMatrixXf& a, const RowMatrixXf& b) {
  EXPECT_EQ(a.rows(), b.rows());
  EXPECT_EQ(a.cols(), b.cols());
  if (a.rows() != b.rows() || a.cols() != b.cols()) return INFINITY;
  return a.rows() == 0 ? 0.0f : (a - b).cwiseAbs().maxCoeff();
}

// Max over rows of min(|q − g|, |q + g|) on the quaternion columns 3..6 (q ≡ −q).
float QuaternionDiff(const RowMatrixXf& a, const RowMatrixXf& b) {
  float worst = 0;
  for (Eigen::Index k = 0; k < a.rows(); ++k) {
    const Eigen::RowVector4f qa = a.row(k).tail<4>(), qb = b.row(k).tail<4>();
    worst =
        std::max(worst, std::min((qa - qb).cwiseAbs().maxCoeff(), (qa + qb).cwiseAbs().maxCoeff()));
  }
  return worst;
}

VertexGraph GraphFromEdgeIndex(const RowMatrixXi& edge_index, int n) {
  VertexGraph g;
  g.row_offsets.assign(n + 1, 0);
  for (Eigen::Index e = 0; e < edge_index.cols(); ++e) ++g.row_offsets[edge_index(1, e) + 1];
  for (int i = 0; i < n; ++i) g.row_offsets[i + 1] += g.row_offsets[i];
  g.neighbours.assign(edge_index.row(0).data(), edge_index.row(0).data() + edge_index.cols());
  return g;
}

class ParityTest : public ::testing::TestWithParam<Case> {
 protected:
  RowMatrixXf F(const std::string& name) {
    absl::StatusOr<RowMatrixXf> m = golden_->FloatMatrix(name);
    EXPECT_TRUE(m.ok()) << m.status();
    return m.ok() ? *m : RowMatrixXf();
  }
  void SetUp() override {
    absl::StatusOr<SafetensorsFile> g = SafetensorsFile::Read(GetParam().golden);
    ASSERT_TRUE(g.ok()) << g.status();
    golden_.emplace(*std::move(g));
    ASSERT_EQ(golden_->metadata().at("format"), "rigless-golden");
    absl::StatusOr<PoseTransferNetwork> net = PoseTransferNetwork::Load(GetParam().weights);
    ASSERT_TRUE(net.ok()) << net.status();
    net_.emplace(*std::move(net));
  }
  // A golden mesh as the network sees it: golden vertices, features and edges.
  NetworkMesh GoldenMesh(const std::string& mesh, const std::string& graph_of) {
    NetworkMesh m;
    m.vertices = F("input." + mesh + ".vertices");
    m.features = F("graph." + mesh + ".features");
    absl::StatusOr<RowMatrixXi> edges = golden_->Int32Matrix("graph." + graph_of + ".edge_index");
    EXPECT_TRUE(edges.ok());
    m.graph = GraphFromEdgeIndex(*edges, static_cast<int>(m.vertices.rows()));
    return m;
  }
  std::optional<SafetensorsFile> golden_;
  std::optional<PoseTransferNetwork> net_;
};

TEST_P(ParityTest, PreprocessingReproducesGoldenInputs) {
  const nlohmann::json inputs = nlohmann::json::parse(golden_->metadata().at("inputs"));
  absl::StatusOr<Mesh> source = ReadMesh(inputs["source_rest"].get<std::string>());
  absl::StatusOr<Mesh> posed = ReadMesh(inputs["source_posed"].get<std::string>());
  absl::StatusOr<Mesh> target = ReadMesh(inputs["target_rest"].get<std::string>());
  ASSERT_TRUE(source.ok() && posed.ok() && target.ok());
  absl::StatusOr<Normalization> ns = ComputeNormalization(source->vertices);
  absl::StatusOr<Normalization> nt = ComputeNormalization(target->vertices);
  ASSERT_TRUE(ns.ok() && nt.ok());
  struct Item {
    std::string name;
    Vertices vertices;
    const Faces* faces;
  };
  const Item items[] = {{"source_rest", Normalize(source->vertices, *ns), &source->faces},
                        {"source_posed", Normalize(posed->vertices, *ns), &source->faces},
                        {"target_rest", Normalize(target->vertices, *nt), &target->faces}};
  for (const Item& item : items) {
    const float dv = MaxAbs(item.vertices, F("input." + item.name + ".vertices"));
    absl::StatusOr<VertexFeatureMatrix> features =
        VertexFeatures(item.vertices, *item.faces, Normalization::Identity());
    ASSERT_TRUE(features.ok());
    const RowMatrixXf golden_features = F("graph." + item.name + ".features");
    const float dn = MaxAbs(features->rightCols<3>(), golden_features.rightCols(3));
    std::printf("[parity] %s %s preprocessing: max |Δvertex| %.3g, max |Δnormal| %.3g\n",
                GetParam().name.c_str(), item.name.c_str(), dv, dn);
    EXPECT_LE(dv, kTolerance) << item.name;
    EXPECT_LE(dn, kTolerance) << item.name;
    if (item.name != "source_posed") {
      absl::StatusOr<VertexGraph> graph =
          BuildVertexGraph(static_cast<int>(item.vertices.rows()), *item.faces);
      ASSERT_TRUE(graph.ok());
      absl::StatusOr<RowMatrixXi> edges =
          golden_->Int32Matrix("graph." + item.name + ".edge_index");
      ASSERT_TRUE(edges.ok());
      const EdgeList mine = graph->ToEdgeList();
      ASSERT_EQ(mine.rows(), edges->cols()) << item.name << ": edge count";
      EXPECT_TRUE(mine.transpose() == *edges) << item.name << ": edge lists differ";
    }
  }
}

TEST_P(ParityTest, NetworkReproducesEveryIntermediate) {
  const NetworkMesh source = GoldenMesh("source_rest", "source_rest");
  const NetworkMesh posed = GoldenMesh("source_posed", "source_rest");
  const NetworkMesh target = GoldenMesh("target_rest", "target_rest");
  Workspace ws;
  const auto relative = [](const RowMatrixXf& a, const RowMatrixXf& golden) {
    return MaxAbs(a, golden) / std::max(1.0f, golden.cwiseAbs().maxCoeff());
  };
  absl::StatusOr<RowMatrixXf> pt = net_->PredictorTrunk(source.features, source.graph, &ws);
  absl::StatusOr<RowMatrixXf> et = net_->EncoderTrunk(source.features, source.graph, &ws);
  ASSERT_TRUE(pt.ok() && et.ok());
  const float d_pt = relative(*pt, F("source_rest.predictor_trunk"));
  const float d_et = relative(*et, F("source_rest.encoder_trunk"));
  EXPECT_LE(d_pt, kTolerance);
  EXPECT_LE(d_et, kTolerance);

  absl::StatusOr<PoseTransferTrace> t = TransferPoseTrace(*net_, source, posed, target, &ws);
  ASSERT_TRUE(t.ok()) << t.status();
  const RowMatrixXf golden_ws = F("source.W");
  int argmax_flips = 0;
  for (Eigen::Index i = 0; i < golden_ws.rows(); ++i) {
    Eigen::Index a, b;
    t->source_weights.row(i).maxCoeff(&a);
    golden_ws.row(i).maxCoeff(&b);
    argmax_flips += a != b;
  }
  const float d_ws = MaxAbs(t->source_weights, golden_ws);
  const float d_wt = MaxAbs(t->target_weights, F("target.W"));
  const float d_cs = MaxAbs(t->source_centres, F("source.C"));
  const float d_ct = MaxAbs(t->target_centres, F("target.C"));
  const float d_zr = MaxAbs(t->source_rest_codes, F("source_rest.Z"));
  const float d_zp = MaxAbs(t->source_posed_codes, F("source_posed.Z"));
  const float d_zt = MaxAbs(t->target_rest_codes, F("target_rest.Z"));
  const RowMatrixXf golden_ts = F("T_s");
  const float d_ts_t = MaxAbs(t->source_transforms.leftCols(3), golden_ts.leftCols(3));
  const float d_ts_q = QuaternionDiff(t->source_transforms, golden_ts);
  const float d_raw = MaxAbs(t->decoder.raw, F("decoder_out"));
  const RowMatrixXf golden_that = F("T_hat");
  const float d_th_t = MaxAbs(t->decoder.transforms.leftCols(3), golden_that.leftCols(3));
  const float d_th_q = QuaternionDiff(t->decoder.transforms, golden_that);
  const float d_out = MaxAbs(t->vertices, F("output.vertices"));
  std::printf(
      "[parity] %s: trunk rel %.2g/%.2g, W %.2g/%.2g (argmax flips %d), C %.2g/%.2g, "
      "Z %.2g/%.2g/%.2g, T^s t %.2g q %.2g, decoder %.2g, T^ t %.2g q %.2g, output %.2g\n",
      GetParam().name.c_str(), d_pt, d_et, d_ws, d_wt, argmax_flips, d_cs, d_ct, d_zr, d_zp, d_zt,
      d_ts_t, d_ts_q, d_raw, d_th_t, d_th_q, d_out);
  EXPECT_EQ(argmax_flips, 0) << "argmax ties between C++ and PyTorch W: T^s may differ";
  for (float d : {d_ws, d_wt, d_cs, d_ct, d_zr, d_zp, d_zt, d_ts_t, d_th_t, d_out}) {
    EXPECT_LE(d, kTolerance);
  }
  // Quaternions from SVDs of nearly isotropic parts are ill-conditioned: looser.
  EXPECT_LE(d_ts_q, 1e-3f);
  EXPECT_LE(d_th_q, 1e-3f);
  EXPECT_LE(d_raw, kTolerance * std::max(1.0f, F("decoder_out").cwiseAbs().maxCoeff()));
}

TEST_P(ParityTest, StagesFedGoldenInputsReproduceGoldenOutputs) {
  // T^s from the golden W: isolates Kabsch from the network's rounding.
  const DenseWeights golden_ws = F("source.W");
  absl::StatusOr<PartRigidFitter> fitter =
      PartRigidFitter::Create(F("input.source_rest.vertices"), golden_ws);
  ASSERT_TRUE(fitter.ok());
  absl::StatusOr<PartTransforms> fit = fitter->Fit(F("input.source_posed.vertices"));
  ASSERT_TRUE(fit.ok());
  const PartTransformVectors ts = EncodePartTransforms(*fit);
  const RowMatrixXf golden_ts = F("T_s");
  EXPECT_LE(MaxAbs(ts.leftCols(3), golden_ts.leftCols(3)), kTolerance);
  EXPECT_LE(QuaternionDiff(ts, golden_ts), 1e-3f);
  // The decoder on the golden codes and T^s.
  absl::StatusOr<DecoderOutput> d =
      net_->Decode(F("source_posed.Z") - F("source_rest.Z"), F("target_rest.Z"), golden_ts);
  ASSERT_TRUE(d.ok());
  EXPECT_LE(MaxAbs(d->raw, F("decoder_out")), kTolerance);
  EXPECT_LE(MaxAbs(d->transforms.leftCols(3), F("T_hat").leftCols(3)), kTolerance);
  EXPECT_LE(QuaternionDiff(d->transforms, F("T_hat")), kTolerance);
  // LBS with the golden W, C and T̂ (parts the source lacks attached to their ancestors).
  absl::StatusOr<PartTransforms> that = DecodePartTransforms(F("T_hat"));
  ASSERT_TRUE(that.ok());
  absl::StatusOr<PartTransforms> applied =
      AttachAbsentParts(*that, PresentParts(golden_ws), net_->config().part_parents, F("target.C"));
  ASSERT_TRUE(applied.ok());
  absl::StatusOr<Vertices> out =
      LbsReference(F("input.target_rest.vertices"), F("target.W"), F("target.C"), *applied);
  ASSERT_TRUE(out.ok());
  EXPECT_LE(MaxAbs(*out, F("output.vertices")), kTolerance);
}

INSTANTIATE_TEST_SUITE_P(Goldens, ParityTest, ::testing::ValuesIn(LoadCases()),
                         [](const ::testing::TestParamInfo<Case>& info) {
                           std::string name = info.param.name;
                           for (char& c : name) {
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return name;
                         });
GTEST_ALLOW_UNINSTANTIATED_PARAMETERIZED_TEST(ParityTest);

TEST(ParityFixture, GoldensWereGenerated) {
  ASSERT_FALSE(LoadCases().empty()) << "no cases.json in $RIGLESS_PARITY_DIR; run through ctest "
                                       "(fixture parity_generate_goldens)";
  if (!testing::SharedDir()) {
    if (testing::RunningUnderCi()) FAIL() << "shared assets missing under CI";
    GTEST_SKIP() << "shared assets not found: only the synthetic case ran";
  }
}

}  // namespace
}  // namespace rigless
