#include "core/geometry/proxy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>
#include <vector>

#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

using Eigen::Vector3f;
using testing::Concat;
using testing::Icosphere;
using testing::Torus;

// Every original vertex has a valid triangle and barycentric weights on the simplex.
void ExpectValidMapping(const Mesh& mesh, const Proxy& proxy) {
  ASSERT_EQ(proxy.triangle.size(), mesh.num_vertices());
  ASSERT_EQ(proxy.barycentric.rows(), mesh.num_vertices());
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    ASSERT_GE(proxy.triangle[v], 0) << "vertex " << v;
    ASSERT_LT(proxy.triangle[v], proxy.mesh.num_faces()) << "vertex " << v;
    ASSERT_GE(proxy.barycentric.row(v).minCoeff(), 0) << "vertex " << v;
    ASSERT_NEAR(proxy.barycentric.row(v).sum(), 1, 1e-5) << "vertex " << v;
  }
  // Every proxy vertex names the original vertex it sits on, exactly.
  ASSERT_EQ(proxy.source_vertex.size(), proxy.mesh.num_vertices());
  for (int p = 0; p < proxy.mesh.num_vertices(); ++p) {
    const int32_t o = proxy.source_vertex[p];
    ASSERT_GE(o, 0) << "proxy vertex " << p;
    ASSERT_LT(o, mesh.num_vertices()) << "proxy vertex " << p;
    ASSERT_TRUE(proxy.mesh.vertices.row(p) == mesh.vertices.row(o)) << "proxy vertex " << p;
  }
}

// Random rows on the simplex (softmax of noise), as skinning weights are.
Eigen::MatrixXf RandomWeights(int rows, int k, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0, 3);
  Eigen::MatrixXf w(rows, k);
  for (int i = 0; i < rows; ++i) {
    for (int j = 0; j < k; ++j) w(i, j) = std::exp(noise(rng));
    w.row(i) /= w.row(i).sum();
  }
  return w;
}

Eigen::MatrixXf SmoothField(const Vertices& v) {
  Eigen::MatrixXf f(v.rows(), 2);
  for (int i = 0; i < v.rows(); ++i) {
    f(i, 0) = std::sin(2 * v(i, 0)) + std::cos(3 * v(i, 1));
    f(i, 1) = std::sin(v(i, 2) + v(i, 0));
  }
  return f;
}

TEST(ProxyTest, MeshWithinBudgetIsItsOwnProxy) {
  Mesh mesh = Concat({Icosphere(2, {0, 0, 0}, 1), Torus(12, 6, 1, 0.2f, {3, 0, 0})});
  // An isolated vertex, unused by any face.
  mesh.vertices.conservativeResize(mesh.num_vertices() + 1, 3);
  mesh.vertices.bottomRows(1) << 0, 1.5f, 0;
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, {.max_faces = mesh.num_faces()});
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  EXPECT_TRUE(proxy->identity);
  EXPECT_TRUE(proxy->mesh.vertices == mesh.vertices);
  EXPECT_TRUE(proxy->mesh.faces == mesh.faces);
  EXPECT_EQ(proxy->num_components, 2);
  ExpectValidMapping(mesh, *proxy);
  // Used vertices map onto themselves: weight 1 on their own corner.
  for (int v = 0; v + 1 < mesh.num_vertices(); ++v) {
    const int t = proxy->triangle[v];
    int corner = -1;
    for (int c = 0; c < 3; ++c) corner = mesh.faces(t, c) == v ? c : corner;
    ASSERT_GE(corner, 0) << "vertex " << v << " mapped to a triangle it is not on";
    EXPECT_EQ(proxy->barycentric(v, corner), 1);
  }
  // The isolated vertex above the sphere's top maps to a triangle at the top.
  const int top = proxy->triangle[mesh.num_vertices() - 1];
  EXPECT_GT(mesh.vertices(mesh.faces(top, 0), 1), 0.8f);
  const Eigen::MatrixXf values = RandomWeights(mesh.num_vertices(), 5, 1);
  EXPECT_TRUE(TransferToOriginal(*proxy, values) == values);
}

TEST(ProxyTest, DecimatesToBudgetAndKeepsEveryComponent) {
  // A big sphere, a small one and a tiny torus: proportional budgets alone
  // would leave the torus 1 face; the floor keeps it.
  const std::vector<Mesh> parts = {Icosphere(5, {0, 0, 0}, 1), Icosphere(2, {2, 0, 0}, 0.2f),
                                   Torus(8, 4, 0.1f, 0.03f, {0, 2, 0})};
  const Mesh mesh = Concat(parts);
  const ProxyOptions options{.max_faces = 1000, .min_faces_per_component = 20};
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, options);
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  EXPECT_FALSE(proxy->identity);
  EXPECT_EQ(proxy->refused_faces, 0);
  EXPECT_EQ(proxy->num_components, 3);
  EXPECT_LE(proxy->mesh.num_faces(), options.max_faces + 3 * options.min_faces_per_component);
  EXPECT_GE(proxy->mesh.num_faces(), options.max_faces / 2);
  ExpectValidMapping(mesh, *proxy);
  // Every part maps only onto proxy triangles inside its own bounding box, and
  // every part has proxy triangles of its own.
  int first = 0;
  for (const Mesh& part : parts) {
    const Vector3f lo = part.vertices.colwise().minCoeff().transpose().array() - 1e-4f;
    const Vector3f hi = part.vertices.colwise().maxCoeff().transpose().array() + 1e-4f;
    std::set<int> triangles;
    for (int v = first; v < first + part.num_vertices(); ++v) triangles.insert(proxy->triangle[v]);
    for (int t : triangles) {
      for (int c = 0; c < 3; ++c) {
        const Vector3f p = proxy->mesh.vertices.row(proxy->mesh.faces(t, c)).transpose();
        ASSERT_TRUE((p.array() >= lo.array()).all() && (p.array() <= hi.array()).all())
            << "part starting at vertex " << first << " mapped onto another part";
      }
    }
    EXPECT_GE(triangles.size(), std::min(part.num_faces(), options.min_faces_per_component) / 2);
    first += part.num_vertices();
  }
}

TEST(ProxyTest, TransferKeepsWeightsOnTheSimplex) {
  const Mesh mesh = Concat({Icosphere(4, {0, 0, 0}, 1), Torus(40, 20, 1, 0.3f, {0, 0, 3})});
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, {.max_faces = 600});
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  const Eigen::MatrixXf weights = RandomWeights(proxy->mesh.num_vertices(), 40, 2);
  const Eigen::MatrixXf full = TransferToOriginal(*proxy, weights);
  ASSERT_EQ(full.rows(), mesh.num_vertices());
  ASSERT_EQ(full.cols(), 40);
  EXPECT_GE(full.minCoeff(), 0);
  EXPECT_LE((full.rowwise().sum().array() - 1).abs().maxCoeff(), 1e-5);
  // Reference: the formula of the header, one entry at a time.
  for (int v = 0; v < mesh.num_vertices(); v += 97) {
    for (int k = 0; k < 40; ++k) {
      float expected = 0;
      for (int c = 0; c < 3; ++c) {
        expected += proxy->barycentric(v, c) * weights(proxy->mesh.faces(proxy->triangle[v], c), k);
      }
      ASSERT_NEAR(full(v, k), expected, 1e-6) << "vertex " << v << " channel " << k;
    }
  }
}

TEST(ProxyTest, SmoothFieldSurvivesTheRoundTrip) {
  const Mesh mesh = Icosphere(5, {0, 0, 0}, 1);  // 10242 vertices, 20480 faces
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, {.max_faces = 2000});
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  const Eigen::MatrixXf back = TransferToOriginal(*proxy, SmoothField(proxy->mesh.vertices));
  const Eigen::MatrixXf truth = SmoothField(mesh.vertices);
  const Eigen::ArrayXXf err = (back - truth).array().abs();
  // The field varies by ~4 over the sphere; proxy edges are ~0.1 long.
  std::printf("smooth field on 2000-face proxy: mean error %.4f, max %.4f\n", err.mean(),
              err.maxCoeff());
  EXPECT_LT(err.mean(), 0.01);
  EXPECT_LT(err.maxCoeff(), 0.06);
}

TEST(ProxyTest, NonManifoldFacesAreLeftOutButTheirVerticesMapped) {
  Mesh sphere = Icosphere(3, {0, 0, 0}, 1);
  Mesh extra;
  // A fin: a third face on edge (0, 1) of the sphere, and a bowtie pair of
  // triangles far away that touch at one vertex, plus a duplicate face.
  extra.vertices.resize(6, 3);
  extra.vertices << 0, 0, 3, 4, 1, 0, 4, -1, 0, 6, 1, 0, 6, -1, 0, 5, 0, 0;
  const int n = sphere.num_vertices();
  Mesh mesh = Concat({sphere, extra});
  const int sphere_faces = sphere.num_faces();
  mesh.faces.conservativeResize(sphere_faces + 4, 3);
  mesh.faces.row(sphere_faces) << sphere.faces(0, 0), sphere.faces(0, 1), n + 0;  // fin
  mesh.faces.row(sphere_faces + 1) << n + 5, n + 1, n + 2;                        // bowtie left
  mesh.faces.row(sphere_faces + 2) << n + 5, n + 3, n + 4;                        // bowtie right
  mesh.faces.row(sphere_faces + 3) = sphere.faces.row(7);                         // duplicate
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, {.max_faces = 200});
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  EXPECT_GE(proxy->refused_faces, 2);  // the fin and the duplicate at least
  ExpectValidMapping(mesh, *proxy);
  // The fin's tip is mapped (to the sphere, its nearest proxy surface).
  EXPECT_GE(proxy->triangle[n], 0);
}

TEST(ProxyTest, RejectsBadInput) {
  const Mesh sphere = Icosphere(1, {0, 0, 0}, 1);
  EXPECT_EQ(BuildProxy(sphere, {.max_faces = 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(BuildProxy(sphere, {.min_faces_per_component = 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(BuildProxy(sphere, {.max_normal_deviation_degrees = 0}).status().code(),
            absl::StatusCode::kInvalidArgument);
  Mesh points = sphere;
  points.faces.resize(0, 3);
  EXPECT_EQ(BuildProxy(points).status().code(), absl::StatusCode::kInvalidArgument);
  Mesh bad = sphere;
  bad.faces(4, 1) = -1;
  const absl::Status s = BuildProxy(bad).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("face 4"), std::string::npos) << s;
}

TEST(ProxyDeathTest, TransferChecksRowCount) {
  const Mesh sphere = Icosphere(1, {0, 0, 0}, 1);
  const Proxy proxy = *BuildProxy(sphere);
  EXPECT_DEATH(TransferToOriginal(proxy, Eigen::MatrixXf::Zero(3, 2)), "proxy has 42 vertices");
}

TEST(ProxyTest, LargeMultiComponentMeshInSeconds) {
  // ~200k vertices in five components: three spheres and two tori.
  const Mesh mesh =
      Concat({Icosphere(6, {0, 0, 0}, 1), Icosphere(6, {3, 0, 0}, 1), Icosphere(6, {0, 3, 0}, 0.5f),
              Torus(200, 200, 1, 0.3f, {0, 0, 3}), Torus(200, 200, 0.5f, 0.1f, {3, 3, 3})});
  ASSERT_GE(mesh.num_vertices(), 200000);
  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, {.max_faces = 5000});
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  const Eigen::MatrixXf weights = RandomWeights(proxy->mesh.num_vertices(), 40, 3);
  const auto t1 = std::chrono::steady_clock::now();
  const Eigen::MatrixXf full = TransferToOriginal(*proxy, weights);
  const double transfer =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  std::printf(
      "BuildProxy: %d vertices, %d faces -> %d vertices, %d faces in %.3f s; "
      "TransferToOriginal of 40 channels in %.4f s\n",
      mesh.num_vertices(), mesh.num_faces(), proxy->mesh.num_vertices(), proxy->mesh.num_faces(),
      seconds, transfer);
  EXPECT_EQ(proxy->num_components, 5);
  EXPECT_LE(proxy->mesh.num_faces(), 5000 + 5 * 8);
  ExpectValidMapping(mesh, *proxy);
  EXPECT_LE((full.rowwise().sum().array() - 1).abs().maxCoeff(), 1e-5);
}

}  // namespace
}  // namespace rigless
