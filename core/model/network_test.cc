#include "core/model/network.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <random>

#include "core/model/transfer.h"
#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

// A closed, irregular test surface: a UV sphere with jittered vertices.
Mesh Sphere(int rings, int segments, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> jitter(-0.02f, 0.02f);
  Mesh m;
  const int n = 2 + (rings - 1) * segments;
  m.vertices.resize(n, 3);
  m.vertices.row(0) << 0, 0.5f, 0;
  m.vertices.row(n - 1) << 0, -0.5f, 0;
  for (int r = 1; r < rings; ++r) {
    const float theta = 3.14159265f * r / rings;
    for (int s = 0; s < segments; ++s) {
      const float phi = 6.2831853f * s / segments;
      m.vertices.row(1 + (r - 1) * segments + s)
          << 0.5f * std::sin(theta) * std::cos(phi) + jitter(rng),
          0.5f * std::cos(theta) + jitter(rng), 0.5f * std::sin(theta) * std::sin(phi);
    }
  }
  std::vector<Eigen::Vector3i> faces;
  const auto at = [&](int r, int s) { return 1 + (r - 1) * segments + (s % segments); };
  for (int s = 0; s < segments; ++s) {
    faces.emplace_back(0, at(1, s + 1), at(1, s));
    faces.emplace_back(n - 1, at(rings - 1, s), at(rings - 1, s + 1));
    for (int r = 1; r + 1 < rings; ++r) {
      faces.emplace_back(at(r, s), at(r, s + 1), at(r + 1, s));
      faces.emplace_back(at(r, s + 1), at(r + 1, s + 1), at(r + 1, s));
    }
  }
  m.faces.resize(static_cast<int>(faces.size()), 3);
  for (size_t f = 0; f < faces.size(); ++f) m.faces.row(f) = faces[f].transpose();
  return m;
}

EdgeConvParams RandomEdgeConv(int c_in, int c_out, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> normal(0.0f, 0.5f);
  std::uniform_real_distribution<float> uniform(0.5f, 2.0f);
  const auto random = [&](int rows, int cols) {
    RowMatrixXf m(rows, cols);
    for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = normal(rng);
    return m;
  };
  const auto bn = [&](int c) {
    BatchNormParams b;
    b.weight = random(1, c);  // about half negative: BN must stay before the max
    b.bias = random(1, c);
    b.running_mean = random(1, c);
    b.running_var.resize(c);
    for (int k = 0; k < c; ++k) b.running_var[k] = uniform(rng);
    return b;
  };
  EdgeConvParams p;
  p.lin0_weight = random(c_out, 2 * c_in);
  p.lin0_bias = random(1, c_out);
  p.bn0 = bn(c_out);
  p.lin1_weight = random(c_out, c_out);
  p.lin1_bias = random(1, c_out);
  p.bn1 = bn(c_out);
  return p;
}

TEST(EdgeConvTest, FastPathMatchesPerEdgeReference) {
  const Mesh mesh = Sphere(30, 40, 1);  // ~1.2k vertices: several edge blocks
  absl::StatusOr<VertexGraph> graph = BuildVertexGraph(mesh.num_vertices(), mesh.faces);
  ASSERT_TRUE(graph.ok());
  for (auto [c_in, c_out] : {std::pair{6, 16}, std::pair{16, 33}}) {
    const EdgeConvParams params = RandomEdgeConv(c_in, c_out, 7 + c_in);
    absl::StatusOr<EdgeConv> conv = EdgeConv::Create(params, 1e-5);
    ASSERT_TRUE(conv.ok());
    RowMatrixXf x = RowMatrixXf::Random(mesh.num_vertices(), c_in);
    Workspace ws;
    RowMatrixXf fast(x.rows(), c_out);
    conv->Forward(x, *graph, &ws, fast);
    const RowMatrixXf reference = EdgeConvReference(params, 1e-5, x, *graph);
    const float scale = reference.cwiseAbs().maxCoeff();
    EXPECT_LT((fast - reference).cwiseAbs().maxCoeff(), 1e-5f * scale) << c_in << "→" << c_out;
    // A reused (grown) workspace gives the same result.
    RowMatrixXf again(x.rows(), c_out);
    conv->Forward(x, *graph, &ws, again);
    EXPECT_EQ(again, fast);
  }
}

// Every compiled SIMD copy this CPU runs (simd_kernels.h) against the per-edge reference,
// on a mesh and on a star whose centre has more edges than one GEMM block.
TEST(EdgeConvTest, EverySupportedKernelCopyMatchesTheReference) {
  const Mesh mesh = Sphere(30, 40, 2);
  absl::StatusOr<VertexGraph> sphere = BuildVertexGraph(mesh.num_vertices(), mesh.faces);
  ASSERT_TRUE(sphere.ok());
  VertexGraph star;  // vertex 0 receives from all others; each other vertex from 0 only
  const int n = kEdgeBlockRows + 200;
  star.row_offsets = {0, n - 1};
  for (int j = 1; j < n; ++j) star.neighbours.push_back(j);
  for (int i = 1; i < n; ++i) {
    star.neighbours.push_back(0);
    star.row_offsets.push_back(static_cast<int32_t>(star.neighbours.size()));
  }
  const std::vector<const simd::KernelTable*> tables = simd::SupportedKernels();
  ASSERT_FALSE(tables.empty());
  EXPECT_STREQ(tables.back()->isa, "baseline");
  for (const VertexGraph* graph : {&*sphere, &star}) {
    const int vertices = static_cast<int>(graph->row_offsets.size()) - 1;
    const EdgeConvParams params = RandomEdgeConv(16, 64, 11);
    absl::StatusOr<EdgeConv> conv = EdgeConv::Create(params, 1e-5);
    ASSERT_TRUE(conv.ok());
    const RowMatrixXf x = RowMatrixXf::Random(vertices, 16);
    const RowMatrixXf reference = EdgeConvReference(params, 1e-5, x, *graph);
    const float scale = reference.cwiseAbs().maxCoeff();
    for (const simd::KernelTable* table : tables) {
      Workspace ws;
      RowMatrixXf out(vertices, 64);
      conv->Forward(x, *graph, &ws, out, table);
      EXPECT_LT((out - reference).cwiseAbs().maxCoeff(), 1e-5f * scale)
          << table->isa << " on " << vertices << " vertices";
    }
  }
}

TEST(DenseLayerTest, EverySupportedKernelCopyMatchesPlainEigen) {
  const RowMatrixXf weight = RowMatrixXf::Random(48, 20), bias = RowMatrixXf::Random(1, 48);
  BatchNormParams bn{Eigen::RowVectorXf::Random(48), Eigen::RowVectorXf::Random(48),
                     Eigen::RowVectorXf::Random(48),
                     Eigen::RowVectorXf::Random(48).array().abs() + 0.5f};
  const RowMatrixXf x = RowMatrixXf::Random(300, 20);
  const BatchNormParams* none = nullptr;
  const BatchNormParams* with = &bn;
  for (const BatchNormParams* norm : {none, with}) {
    absl::StatusOr<DenseLayer> layer = DenseLayer::Create(weight, bias, norm, 1e-5);
    ASSERT_TRUE(layer.ok());
    RowMatrixXf expected = (x * weight.transpose()).rowwise() + Eigen::RowVectorXf(bias);
    if (norm != nullptr) {
      const ChannelAffine a = ChannelAffine::FoldBatchNorm(bn, 1e-5);
      for (Eigen::Index r = 0; r < expected.rows(); ++r) {
        expected.row(r) = expected.row(r).cwiseMax(0.0f).cwiseProduct(a.scale) + a.shift;
      }
    }
    for (const simd::KernelTable* table : simd::SupportedKernels()) {
      RowMatrixXf y(300, 48);
      layer->Forward(x, y, table);
      EXPECT_LT((y - expected).cwiseAbs().maxCoeff(), 1e-4f) << table->isa;
    }
  }
}

class TinyNetworkTest : public ::testing::Test {
 protected:
  void SetUp() override {
    absl::StatusOr<PoseTransferNetwork> net =
        PoseTransferNetwork::Load(testing::RepoDir() / "models/tiny/model.safetensors");
    ASSERT_TRUE(net.ok()) << net.status();
    net_.emplace(*std::move(net));
    const Mesh m = Sphere(12, 16, 3);
    absl::StatusOr<NetworkMesh> mesh = MakeNetworkMesh(m.vertices, m.faces);
    ASSERT_TRUE(mesh.ok());
    mesh_ = *std::move(mesh);
  }
  std::optional<PoseTransferNetwork> net_;
  NetworkMesh mesh_;
};

TEST_F(TinyNetworkTest, SkinningRowsAreOnTheSimplex) {
  absl::StatusOr<DenseWeights> w = net_->PredictSkinning(mesh_.features, mesh_.graph);
  ASSERT_TRUE(w.ok()) << w.status();
  ASSERT_EQ(w->cols(), 40);
  EXPECT_GE(w->minCoeff(), 0.0f);
  EXPECT_LT((w->rowwise().sum().array() - 1.0f).abs().maxCoeff(), 1e-5f);
}

TEST_F(TinyNetworkTest, RestPoseTransferOfAMeshOntoItselfIsTheIdentity) {
  // Zero code delta and identity T^s: the residual decoder still moves the parts
  // (its last layer is random), so check only the source side: T^s = identity.
  absl::StatusOr<PoseTransferTrace> t = TransferPoseTrace(*net_, mesh_, mesh_, mesh_);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_LT(t->source_transforms.leftCols<3>().cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_LT((t->source_transforms.col(3).array() - 1.0f).abs().maxCoeff(), 1e-6f);
  EXPECT_EQ(t->source_rest_codes, t->source_posed_codes);
  EXPECT_EQ(t->vertices.rows(), mesh_.vertices.rows());
}

TEST_F(TinyNetworkTest, SharedWorkspaceAcrossMeshSizesGivesTheSameResults) {
  const Mesh big = Sphere(30, 40, 5);
  absl::StatusOr<NetworkMesh> other = MakeNetworkMesh(big.vertices, big.faces);
  ASSERT_TRUE(other.ok());
  Workspace ws;
  absl::StatusOr<DenseWeights> w_big = net_->PredictSkinning(other->features, other->graph, &ws);
  absl::StatusOr<DenseWeights> w_small = net_->PredictSkinning(mesh_.features, mesh_.graph, &ws);
  absl::StatusOr<DenseWeights> w_fresh = net_->PredictSkinning(mesh_.features, mesh_.graph);
  ASSERT_TRUE(w_big.ok() && w_small.ok() && w_fresh.ok());
  EXPECT_EQ(*w_small, *w_fresh);
}

TEST_F(TinyNetworkTest, RejectsMismatchedInputs) {
  VertexGraph broken = mesh_.graph;
  broken.neighbours[3] = 100000;
  EXPECT_THAT(net_->PredictSkinning(mesh_.features, broken).status().message(),
              ::testing::HasSubstr("outside [0,"));
  const VertexFeatureMatrix fewer = mesh_.features.topRows(5);
  EXPECT_THAT(net_->PredictSkinning(fewer, mesh_.graph).status().message(),
              ::testing::HasSubstr("features have 5 rows"));
  const DenseWeights h = DenseWeights::Constant(mesh_.features.rows(), 39, 0.1f);
  EXPECT_THAT(net_->Encode(mesh_.features, mesh_.graph, h).status().message(),
              ::testing::HasSubstr("part pooling weights"));
  const PartCodes z = PartCodes::Zero(40, 16);
  EXPECT_FALSE(net_->Decode(z, z, PartTransformVectors::Zero(39, 7)).ok());
}

}  // namespace
}  // namespace rigless
