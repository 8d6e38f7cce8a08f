#include "core/preprocess/proxy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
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
using testing::Jittered;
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
  EXPECT_TRUE(ProxyToOriginal(*proxy, values) == values);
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
  const Eigen::MatrixXf full = ProxyToOriginal(*proxy, weights);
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
  const Eigen::MatrixXf back = ProxyToOriginal(*proxy, SmoothField(proxy->mesh.vertices));
  const Eigen::MatrixXf truth = SmoothField(mesh.vertices);
  const Eigen::ArrayXXf err = (back - truth).array().abs();
  // The field varies by ~4 over the sphere; proxy edges are ~0.1 long.
  std::printf("smooth field on 2000-face proxy: mean error %.4f, max %.4f\n", err.mean(),
              err.maxCoeff());
  EXPECT_LT(err.mean(), 0.01);
  EXPECT_LT(err.maxCoeff(), 0.06);
}

TEST(ProxyTest, FacesLeftOutButTheirVerticesMapped) {
  Mesh sphere = Icosphere(3, {0, 0, 0}, 1);
  Mesh extra;
  // A fin: a third face on edge (0, 1) of the sphere; a bowtie pair of
  // triangles far away that touch at one vertex; a duplicate face; two faces
  // that repeat a vertex, one of them the only face of a vertex below the sphere.
  extra.vertices.resize(7, 3);
  extra.vertices << 0, 0, 3, 4, 1, 0, 4, -1, 0, 6, 1, 0, 6, -1, 0, 5, 0, 0, 0, -3, 0;
  const int n = sphere.num_vertices();
  Mesh mesh = Concat({sphere, extra});
  const int sphere_faces = sphere.num_faces();
  mesh.faces.conservativeResize(sphere_faces + 6, 3);
  mesh.faces.row(sphere_faces) << sphere.faces(0, 0), sphere.faces(0, 1), n + 0;  // fin
  mesh.faces.row(sphere_faces + 1) << n + 5, n + 1, n + 2;                        // bowtie left
  mesh.faces.row(sphere_faces + 2) << n + 5, n + 3, n + 4;                        // bowtie right
  mesh.faces.row(sphere_faces + 3) = sphere.faces.row(7);                         // duplicate
  mesh.faces.row(sphere_faces + 4) << n + 6, n + 6, sphere.faces(3, 0);           // repeats
  mesh.faces.row(sphere_faces + 5) << sphere.faces(5, 1), 0, sphere.faces(5, 1);  // repeats
  const ProxyOptions options{.max_faces = 200};
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, options);
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  // At least the two that repeat a vertex and the fin (OpenMesh's halfedge mesh
  // refuses it; the duplicate goes either that way or with the folded faces of
  // stage 1).
  EXPECT_GE(proxy->refused_faces, 3);
  // The sphere with its fin, and the bowtie (one component through its shared vertex).
  EXPECT_EQ(proxy->num_components, 2);
  EXPECT_LE(proxy->mesh.num_faces(), options.max_faces + 2 * 8);
  ExpectValidMapping(mesh, *proxy);
  // No proxy face repeats a vertex, and no two share their three vertices.
  std::set<std::array<int32_t, 3>> corners;
  for (int f = 0; f < proxy->mesh.num_faces(); ++f) {
    std::array<int32_t, 3> c = {proxy->mesh.faces(f, 0), proxy->mesh.faces(f, 1),
                                proxy->mesh.faces(f, 2)};
    ASSERT_TRUE(c[0] != c[1] && c[1] != c[2] && c[2] != c[0]) << "face " << f;
    std::sort(c.begin(), c.end());
    ASSERT_TRUE(corners.insert(c).second) << "face " << f << " repeats another";
  }
  // The fin's tip maps to its component, the sphere: a triangle near the tip.
  const int tip = proxy->triangle[n];
  EXPECT_GT(proxy->mesh.vertices(proxy->mesh.faces(tip, 0), 2), 0.6f);
  // The vertex only a face that repeats a vertex uses maps to the nearest proxy
  // surface, the sphere's bottom.
  const int bottom = proxy->triangle[n + 6];
  EXPECT_LT(proxy->mesh.vertices(proxy->mesh.faces(bottom, 0), 1), -0.8f);
  // The bowtie is small (2 faces, within its floor): kept whole.
  int bowtie_faces = 0;
  for (int f = 0; f < proxy->mesh.num_faces(); ++f) {
    bowtie_faces += proxy->mesh.vertices(proxy->mesh.faces(f, 0), 0) > 3;
  }
  EXPECT_EQ(bowtie_faces, 2);
}

// Triangle soups with every kind of non-manifold configuration (edges of three faces, fans
// joined at a vertex, repeated faces): the faces OpenMesh cannot hold are counted in
// refused_faces, and nothing of OpenMesh's own error output ("PolyMeshT::add_face: complex
// edge", "patch re-linking failed") reaches stderr, where a user would see it.
TEST(ProxyTest, NonManifoldSoupsAreCountedAndPrintNothing) {
  int refused = 0;
  for (uint32_t seed = 0; seed < 40; ++seed) {
    std::mt19937 rng(seed);
    std::uniform_int_distribution<int> corner(0, 29);
    std::uniform_real_distribution<float> unit(0, 1);
    Mesh soup;
    soup.vertices.resize(30, 3);
    for (int i = 0; i < 30; ++i) soup.vertices.row(i) << unit(rng), unit(rng), unit(rng);
    soup.faces.resize(200, 3);
    for (int f = 0; f < 200; ++f) soup.faces.row(f) << corner(rng), corner(rng), corner(rng);
    ::testing::internal::CaptureStderr();
    absl::StatusOr<Proxy> proxy = BuildProxy(soup, {.max_faces = 40});
    const std::string printed = ::testing::internal::GetCapturedStderr();
    ASSERT_TRUE(proxy.ok()) << proxy.status();
    EXPECT_EQ(printed, "") << "seed " << seed;
    refused += proxy->refused_faces;
  }
  EXPECT_GT(refused, 40 * 50);  // most of each soup cannot be a halfedge mesh
}

TEST(ProxyTest, FloorHoldsWhenTheBudgetIsTiny) {
  // 30 spheres of 320 faces, a budget of 100 faces: every component gets only
  // its floor, and the simplifier must still leave each at least that many.
  std::vector<Mesh> parts;
  for (int i = 0; i < 30; ++i) parts.push_back(Icosphere(2, {3.0f * i, 0, 0}, 1));
  const Mesh mesh = Concat(parts);
  for (int floor : {1, 4, 8}) {
    const ProxyOptions options{.max_faces = 100, .min_faces_per_component = floor};
    absl::StatusOr<Proxy> proxy = BuildProxy(mesh, options);
    ASSERT_TRUE(proxy.ok()) << proxy.status();
    EXPECT_EQ(proxy->num_components, 30);
    ExpectValidMapping(mesh, *proxy);
    std::vector<int> faces_of_part(30, 0);
    for (int f = 0; f < proxy->mesh.num_faces(); ++f) {
      const float x = proxy->mesh.vertices(proxy->mesh.faces(f, 0), 0);
      ++faces_of_part[static_cast<int>(std::lround(x / 3))];
    }
    for (int i = 0; i < 30; ++i) {
      EXPECT_GE(faces_of_part[i], floor) << "sphere " << i << ", floor " << floor;
    }
  }
}

TEST(ProxyTest, Deterministic) {
  const Mesh mesh =
      Jittered(Concat({Icosphere(4, {0, 0, 0}, 1), Torus(60, 30, 1, 0.3f, {0, 0, 3})}), 0.01f, 7);
  const ProxyOptions options{.max_faces = 700};
  absl::StatusOr<Proxy> a = BuildProxy(mesh, options);
  absl::StatusOr<Proxy> b = BuildProxy(mesh, options);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE(a->mesh.vertices == b->mesh.vertices);
  EXPECT_TRUE(a->mesh.faces == b->mesh.faces);
  EXPECT_EQ(a->source_vertex, b->source_vertex);
  EXPECT_EQ(a->triangle, b->triangle);
  EXPECT_TRUE(a->barycentric == b->barycentric);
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
  EXPECT_DEATH(ProxyToOriginal(proxy, Eigen::MatrixXf::Zero(3, 2)), "proxy has 42 vertices");
}

TEST(ProxyTest, LargeMultiComponentMesh) {
  // ~200k vertices in five components: three spheres and two tori. (Its speed
  // is measured by bench/run's prepare rows, not here.)
  const Mesh mesh =
      Concat({Icosphere(6, {0, 0, 0}, 1), Icosphere(6, {3, 0, 0}, 1), Icosphere(6, {0, 3, 0}, 0.5f),
              Torus(200, 200, 1, 0.3f, {0, 0, 3}), Torus(200, 200, 0.5f, 0.1f, {3, 3, 3})});
  ASSERT_GE(mesh.num_vertices(), 200000);
  absl::StatusOr<Proxy> proxy = BuildProxy(mesh, {.max_faces = 5000});
  ASSERT_TRUE(proxy.ok()) << proxy.status();
  std::printf("BuildProxy: %d vertices, %d faces -> %d vertices, %d faces\n", mesh.num_vertices(),
              mesh.num_faces(), proxy->mesh.num_vertices(), proxy->mesh.num_faces());
  EXPECT_EQ(proxy->num_components, 5);
  EXPECT_EQ(proxy->refused_faces, 0);
  EXPECT_LE(proxy->mesh.num_faces(), 5000 + 5 * 8);
  EXPECT_GE(proxy->mesh.num_faces(), 4900);
  ExpectValidMapping(mesh, *proxy);
  const Eigen::MatrixXf weights = RandomWeights(proxy->mesh.num_vertices(), 40, 3);
  const Eigen::MatrixXf full = ProxyToOriginal(*proxy, weights);
  EXPECT_GE(full.minCoeff(), 0);
  EXPECT_LE((full.rowwise().sum().array() - 1).abs().maxCoeff(), 1e-5);
  // Collapsed vertices lie close to the proxy surface they map to: a torus of
  // tube radius 0.1 decimated to ~1000 faces stays within a few hundredths.
  float worst = 0;
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    Eigen::Vector3f on_proxy = Eigen::Vector3f::Zero();
    for (int c = 0; c < 3; ++c) {
      on_proxy += proxy->barycentric(v, c) *
                  proxy->mesh.vertices.row(proxy->mesh.faces(proxy->triangle[v], c)).transpose();
    }
    worst = std::max(worst, (on_proxy - mesh.vertices.row(v).transpose()).norm());
  }
  std::printf("largest distance from a vertex to its proxy point: %.4f\n", worst);
  EXPECT_LT(worst, 0.05f);
}

}  // namespace
}  // namespace rigless
