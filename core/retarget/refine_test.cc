#include "core/retarget/refine.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <memory>
#include <random>

#include "core/retarget/retargeter.h"
#include "core/skinning/rotation.h"
#include "core/skinning/test_util.h"
#include "tests/testing/shared_assets.h"
#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

using skinning_testing::RandomTransforms;
using skinning_testing::RealisticWeights;

// A character-sized closed surface in the normalised frame (1 tall, centred
// in x and z like RandomPoints), with LBS weights over `num_parts` parts.
struct Fixture {
  Mesh mesh;
  SparseWeights weights;
  PartCentres centres;
};

Fixture MakeFixture(int level, int num_parts, uint32_t seed) {
  Fixture f;
  f.mesh =
      testing::Jittered(testing::Icosphere(level, Eigen::Vector3f(0, 0.5f, 0), 0.5f), 0.002f, seed);
  f.mesh.vertices.col(0) *= 0.5f;
  f.mesh.vertices.col(2) *= 0.2f;
  std::mt19937 rng(seed);
  const DenseWeights dense = RealisticWeights(f.mesh.vertices, num_parts, 0.12f, rng);
  absl::StatusOr<PartCentres> centres = ComputePartCentres(f.mesh.vertices, dense);
  EXPECT_TRUE(centres.ok()) << centres.status();
  f.centres = *centres;
  absl::StatusOr<SparseWeights> sparse = TopK(dense, 8);
  EXPECT_TRUE(sparse.ok()) << sparse.status();
  f.weights = *sparse;
  return f;
}

RefineProblem MakeProblem(const Fixture& f) {
  absl::StatusOr<RefineProblem> problem =
      RefineProblem::Create(f.mesh.vertices, f.mesh.faces, f.weights, f.centres);
  EXPECT_TRUE(problem.ok()) << problem.status();
  return *std::move(problem);
}

// Every part moved by the same rigid motion p -> R p + b.
PartTransforms SameRigidMotion(const PartCentres& centres, const Eigen::Matrix3f& r,
                               const Eigen::Vector3f& b) {
  PartTransforms t = PartTransforms::Identity(static_cast<int>(centres.rows()));
  for (int k = 0; k < t.num_parts(); ++k) {
    const Eigen::Vector3f c = centres.row(k).transpose();
    t.rotations[k] = r;
    t.translations[k] = b + r * c - c;
  }
  return t;
}

// `base` with every part independently perturbed (rotations ~ rot_std rad,
// translations ~ trans_std per axis).
PartTransforms Perturbed(const PartTransforms& base, float rot_std, float trans_std,
                         uint32_t seed) {
  std::mt19937 rng(seed);
  const PartTransforms noise = RandomTransforms(base.num_parts(), rot_std, trans_std, rng);
  PartTransforms t = base;
  for (int k = 0; k < t.num_parts(); ++k) {
    t.rotations[k] = noise.rotations[k] * base.rotations[k];
    t.translations[k] += noise.translations[k];
  }
  return t;
}

double MaxDifference(const PartTransforms& a, const PartTransforms& b) {
  double d = 0;
  for (int k = 0; k < a.num_parts(); ++k) {
    d = std::max<double>(d, (a.rotations[k] - b.rotations[k]).cwiseAbs().maxCoeff());
    d = std::max<double>(d, (a.translations[k] - b.translations[k]).cwiseAbs().maxCoeff());
  }
  return d;
}

// Mean over the mesh's unique edges of ((|e_posed|² − |e_rest|²) / L²)², L² the
// mean squared rest length: the edge term straight from its definition.
double EdgeTermOf(const Mesh& rest, const Vertices& posed) {
  std::vector<std::pair<int, int>> edges;
  for (Eigen::Index f = 0; f < rest.faces.rows(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int a = rest.faces(f, c), b = rest.faces(f, (c + 1) % 3);
      edges.emplace_back(std::min(a, b), std::max(a, b));
    }
  }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  double mean_rest = 0;
  for (const auto& [a, b] : edges)
    mean_rest += (rest.vertices.row(a) - rest.vertices.row(b)).squaredNorm();
  mean_rest /= static_cast<double>(edges.size());
  double sum = 0;
  for (const auto& [a, b] : edges) {
    const double r = ((posed.row(a) - posed.row(b)).squaredNorm() -
                      (rest.vertices.row(a) - rest.vertices.row(b)).squaredNorm()) /
                     mean_rest;
    sum += r * r;
  }
  return sum / static_cast<double>(edges.size());
}

TEST(RefineTest, GradientMatchesFiniteDifferences) {
  const Fixture f = MakeFixture(2, 12, 3);
  const RefineProblem problem = MakeProblem(f);
  const PartTransforms initial = Perturbed(PartTransforms::Identity(12), 0.2f, 0.02f, 5);
  // Away from the prior's minimum, so that both terms contribute.
  const PartTransforms current = Perturbed(initial, 0.1f, 0.01f, 6);
  RefineOptions options;
  options.prior_weight = 0.05f;
  Eigen::VectorXd gradient;
  problem.Objective(current, initial, options, &gradient);
  ASSERT_EQ(gradient.size(), 6 * 12);

  const double h = 1e-3;
  for (int k = 0; k < 12; ++k) {
    for (int c = 0; c < 6; ++c) {
      PartTransforms plus = current, minus = current;
      if (c < 3) {
        plus.translations[k][c] += static_cast<float>(h);
        minus.translations[k][c] -= static_cast<float>(h);
      } else {
        Eigen::Vector3f axis = Eigen::Vector3f::Zero();
        axis[c - 3] = static_cast<float>(h);
        plus.rotations[k] = RotationVectorToMatrix(axis) * current.rotations[k];
        minus.rotations[k] = RotationVectorToMatrix(-axis) * current.rotations[k];
      }
      const double numeric =
          (problem.Objective(plus, initial, options) - problem.Objective(minus, initial, options)) /
          (2 * h);
      EXPECT_NEAR(gradient[6 * k + c], numeric, 2e-3 * gradient.cwiseAbs().maxCoeff() + 1e-4)
          << "part " << k << " component " << c;
    }
  }
}

TEST(RefineTest, ReducesEdgeTermOfPerturbedTransformsAndNeverIncreasesObjective) {
  const Fixture f = MakeFixture(3, 40, 7);
  const RefineProblem problem = MakeProblem(f);
  const Eigen::Matrix3f r = RotationVectorToMatrix(Eigen::Vector3f(0.3f, -0.5f, 0.2f));
  const PartTransforms initial =
      Perturbed(SameRigidMotion(f.centres, r, Eigen::Vector3f(0.1f, 0, 0)), 0.1f, 0.01f, 11);
  double previous = std::numeric_limits<double>::infinity();
  for (int iterations : {0, 1, 2, 3, 5, 10}) {
    RefineOptions options;
    options.iterations = iterations;
    RefineReport report;
    absl::StatusOr<PartTransforms> refined = problem.Refine(initial, options, &report);
    ASSERT_TRUE(refined.ok()) << refined.status();
    EXPECT_LE(report.final_objective, report.initial_objective);
    EXPECT_LE(report.final_objective, previous) << iterations << " iterations";
    previous = report.final_objective;
    // The report describes the returned transforms.
    double edge_term = 0;
    EXPECT_NEAR(problem.Objective(*refined, initial, options, nullptr, &edge_term),
                report.final_objective, 1e-9 + 1e-6 * report.final_objective);
    absl::StatusOr<Vertices> posed = LbsTopK(f.mesh.vertices, f.weights, f.centres, *refined);
    ASSERT_TRUE(posed.ok());
    EXPECT_NEAR(EdgeTermOf(f.mesh, *posed), report.final_edge_term,
                1e-6 + 1e-4 * report.final_edge_term);
    if (iterations == 0) {
      EXPECT_EQ(MaxDifference(*refined, initial), 0.0);
    }
    if (iterations >= 3) {
      EXPECT_LT(report.final_edge_term, 0.5 * report.initial_edge_term) << iterations;
    }
  }
}

TEST(RefineTest, LeavesExactRigidMotionsUnchanged) {
  const Fixture f = MakeFixture(2, 20, 13);
  const RefineProblem problem = MakeProblem(f);
  const PartTransforms rigid =
      SameRigidMotion(f.centres, RotationVectorToMatrix(Eigen::Vector3f(0.4f, 1.1f, -0.3f)),
                      Eigen::Vector3f(0.2f, -0.1f, 0.05f));
  RefineOptions options;
  options.iterations = 5;
  RefineReport report;
  absl::StatusOr<PartTransforms> refined = problem.Refine(rigid, options, &report);
  ASSERT_TRUE(refined.ok()) << refined.status();
  EXPECT_LT(report.initial_edge_term, 1e-10);
  EXPECT_LT(MaxDifference(*refined, rigid), 1e-5);
}

TEST(RefineTest, RejectsBadInput) {
  const Fixture f = MakeFixture(1, 6, 17);
  const RefineProblem problem = MakeProblem(f);
  RefineOptions options;
  options.iterations = -1;
  EXPECT_EQ(problem.Refine(PartTransforms::Identity(6), options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.iterations = 2;
  options.damping = 0;
  EXPECT_EQ(problem.Refine(PartTransforms::Identity(6), options).status().code(),
            absl::StatusCode::kInvalidArgument);
  options.damping = 1e-3f;
  EXPECT_EQ(problem.Refine(PartTransforms::Identity(5), options).status().code(),
            absl::StatusCode::kInvalidArgument);
  Faces faces = f.mesh.faces;
  faces(3, 1) = static_cast<int32_t>(f.mesh.vertices.rows());
  absl::StatusOr<RefineProblem> bad =
      RefineProblem::Create(f.mesh.vertices, faces, f.weights, f.centres);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("face 3"), std::string::npos) << bad.status();
}

// The size the retargeter runs it at (a ~1.5k-face proxy, K = 40, top-8
// weights); prints the time so that regressions show in the test log.
TEST(RefineTest, CostAtNetworkSize) {
  const Fixture f = MakeFixture(3, 40, 19);  // 1280 faces
  const PartTransforms initial = Perturbed(PartTransforms::Identity(40), 0.1f, 0.01f, 23);
  RefineOptions options;
  options.iterations = 3;
  const auto start = std::chrono::steady_clock::now();
  constexpr int kRuns = 10;
  for (int run = 0; run < kRuns; ++run) {
    absl::StatusOr<PartTransforms> refined =
        RefinePartTransforms(f.mesh.vertices, f.mesh.faces, f.weights, f.centres, initial, options);
    ASSERT_TRUE(refined.ok()) << refined.status();
  }
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count() /
      kRuns;
  std::printf("refine: %d faces, K=40, 3 iterations: %.2f ms\n",
              static_cast<int>(f.mesh.faces.rows()), ms);
}

// Through the retargeter on a mesh within the proxy budget (the proxy is the
// mesh): the output's edge term can only go down, and refinement off is the
// unrefined result exactly.
TEST(RefineTest, TransferWithRefinementDoesNotStretchTheTarget) {
  absl::StatusOr<PoseTransferNetwork> network =
      PoseTransferNetwork::Load(testing::RepoDir() / "models/tiny/model.safetensors");
  ASSERT_TRUE(network.ok()) << network.status();
  absl::StatusOr<std::unique_ptr<Retargeter>> retargeter =
      Retargeter::Create(std::make_shared<const PoseTransferNetwork>(*std::move(network)));
  ASSERT_TRUE(retargeter.ok()) << retargeter.status();
  const Mesh source_mesh = testing::StickFigure(1);
  const Mesh target_mesh = testing::Jittered(testing::StickFigure(1), 0.01f, 29);
  ASSERT_LE(target_mesh.num_faces(), (*retargeter)->proxy_max_faces());
  auto source = (*retargeter)->PrepareMesh(source_mesh, "source");
  auto target = (*retargeter)->PrepareMesh(target_mesh, "target");
  ASSERT_TRUE(source.ok()) << source.status();
  ASSERT_TRUE(target.ok()) << target.status();
  Vertices frame = source_mesh.vertices;
  const Eigen::Matrix3f r = RotationVectorToMatrix(Eigen::Vector3f(0.6f, 0, 0));
  for (Eigen::Index i = 0; i < frame.rows(); ++i) {
    if (frame(i, 1) > 0.9f) frame.row(i) = (r * frame.row(i).transpose()).transpose();
  }

  FrameOptions plain;
  FrameOptions refined = plain;
  refined.refine.iterations = 4;
  auto unrefined_out = (*retargeter)->RetargetFrame(**source, frame, **target, plain);
  auto refined_out = (*retargeter)->RetargetFrame(**source, frame, **target, refined);
  ASSERT_TRUE(unrefined_out.ok()) << unrefined_out.status();
  ASSERT_TRUE(refined_out.ok()) << refined_out.status();
  const double before = EdgeTermOf(target_mesh, *unrefined_out);
  const double after = EdgeTermOf(target_mesh, *refined_out);
  EXPECT_LE(after, before * (1 + 1e-4));
  EXPECT_GT((*refined_out - *unrefined_out).cwiseAbs().maxCoeff(), 0.0f);

  refined.refine.iterations = 0;
  auto off = (*retargeter)->RetargetFrame(**source, frame, **target, refined);
  ASSERT_TRUE(off.ok());
  EXPECT_EQ((*off - *unrefined_out).cwiseAbs().maxCoeff(), 0.0f);
}

}  // namespace
}  // namespace rigless
