#include "tests/testing/test_meshes.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <functional>
#include <set>
#include <string>
#include <utility>

namespace rigless::testing {
namespace {

using Eigen::Vector3f;

constexpr double kPi = 3.14159265358979323846;

Vector3f Corner(const Mesh& m, int f, int c) { return m.vertices.row(m.faces(f, c)).transpose(); }

// Σ (a · (b × c)) / 6 over the faces: the enclosed volume, positive when every
// face is counter-clockwise seen from outside.
double SignedVolume(const Mesh& m) {
  double volume = 0;
  for (int f = 0; f < m.num_faces(); ++f) {
    volume += Corner(m, f, 0).dot(Corner(m, f, 1).cross(Corner(m, f, 2))) / 6.0;
  }
  return volume;
}

// Every face's normal points away from `inside(face centroid)`, the nearest point
// of the solid's core (its centre for a convex solid): that point lies strictly
// behind the face's plane.
void ExpectFacesPointAway(const Mesh& m, const std::function<Vector3f(const Vector3f&)>& inside,
                          const std::string& name) {
  for (int f = 0; f < m.num_faces(); ++f) {
    const Vector3f a = Corner(m, f, 0), b = Corner(m, f, 1), c = Corner(m, f, 2);
    const Vector3f normal = (b - a).cross(c - a);
    const Vector3f centroid = (a + b + c) / 3;
    ASSERT_GT(normal.norm(), 0) << name << " face " << f << " is degenerate";
    EXPECT_GT(normal.normalized().dot(centroid - inside(centroid)), 1e-3f)
        << name << " face " << f << " faces inward or sideways";
  }
}

// Closed and consistently oriented: every directed edge appears once and its
// reverse appears once.
void ExpectClosedAndOriented(const Mesh& m, const std::string& name) {
  std::set<std::pair<int, int>> edges;
  for (int f = 0; f < m.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const std::pair<int, int> e(m.faces(f, c), m.faces(f, (c + 1) % 3));
      EXPECT_TRUE(edges.insert(e).second)
          << name << ": directed edge " << e.first << "→" << e.second << " twice";
    }
  }
  for (const auto& [a, b] : edges) {
    EXPECT_TRUE(edges.count({b, a})) << name << ": edge " << a << "→" << b << " is a border";
  }
}

TEST(TestMeshesTest, BoxFacesOutward) {
  const Vector3f lo(-1, 0.5f, 2), hi(3, 1.5f, 2.5f);
  const Mesh box = Box(lo, hi);
  ASSERT_EQ(box.num_vertices(), 8);
  ASSERT_EQ(box.num_faces(), 12);
  EXPECT_NEAR(SignedVolume(box), (hi - lo).prod(), 1e-5);
  const Vector3f centre = (lo + hi) / 2;
  ExpectFacesPointAway(
      box, [&](const Vector3f&) { return centre; }, "box");
  ExpectClosedAndOriented(box, "box");
  // The documented vertex layout: bit d of the index selects hi on axis d.
  for (int i = 0; i < 8; ++i) {
    for (int d = 0; d < 3; ++d) {
      EXPECT_EQ(box.vertices(i, d), (i >> d) & 1 ? hi[d] : lo[d]) << "vertex " << i;
    }
  }
}

TEST(TestMeshesTest, ConvexSolidsFaceOutward) {
  const Vector3f centre(0.5f, -1, 2);
  const Mesh sphere = Icosphere(2, centre, 0.7f);
  EXPECT_EQ(sphere.num_faces(), 20 * 16);
  // An inscribed polyhedron: a little less than the ball's (4/3)π r³.
  const double ball = 4.0 / 3.0 * kPi * std::pow(0.7, 3);
  EXPECT_GT(SignedVolume(sphere), 0.9 * ball);
  EXPECT_LT(SignedVolume(sphere), ball);
  ExpectFacesPointAway(
      sphere, [&](const Vector3f&) { return centre; }, "icosphere");
  ExpectClosedAndOriented(sphere, "icosphere");

  const Mesh octahedron = Octahedron();
  EXPECT_NEAR(SignedVolume(octahedron), 4.0 / 3.0, 1e-6);
  ExpectFacesPointAway(
      octahedron, [](const Vector3f&) { return Vector3f::Zero(); }, "octahedron");
  ExpectClosedAndOriented(octahedron, "octahedron");
}

TEST(TestMeshesTest, TorusFacesAwayFromItsCoreCircle) {
  const Vector3f centre(1, 2, -1);
  const float big_r = 1, small_r = 0.3f;
  const Mesh torus = Torus(24, 12, big_r, small_r, centre);
  EXPECT_EQ(torus.num_vertices(), 24 * 12);
  EXPECT_EQ(torus.num_faces(), 2 * 24 * 12);
  const double volume = 2 * kPi * kPi * big_r * small_r * small_r;
  EXPECT_GT(SignedVolume(torus), 0.9 * volume);
  EXPECT_LT(SignedVolume(torus), volume);
  // The core circle lies in the plane y = centre.y around +Y.
  auto core = [&](const Vector3f& p) {
    Vector3f radial = p - centre;
    radial.y() = 0;
    return Vector3f(centre + big_r * radial.normalized());
  };
  ExpectFacesPointAway(torus, core, "torus");
  ExpectClosedAndOriented(torus, "torus");
}

TEST(TestMeshesTest, ConcatOffsetsFacesOfLaterParts) {
  const Mesh a = Triangle({0, 0, 0}, {1, 0, 0}, {0, 1, 0});
  const Mesh b = Octahedron();
  const Mesh both = Concat({a, b});
  ASSERT_EQ(both.num_vertices(), 3 + 6);
  ASSERT_EQ(both.num_faces(), 1 + 8);
  EXPECT_TRUE(both.vertices.topRows(3) == a.vertices);
  EXPECT_TRUE(both.vertices.bottomRows(6) == b.vertices);
  EXPECT_TRUE(both.faces.topRows(1) == a.faces);
  EXPECT_TRUE(both.faces.bottomRows(8) == (b.faces.array() + 3).matrix());
}

TEST(TestMeshesTest, JitteredIsBoundedDeterministicAndBreaksRepeats) {
  const Mesh torus = Torus(16, 8, 1, 0.3f, {0, 0, 0});
  const Mesh a = Jittered(torus, 0.01f, 7);
  EXPECT_TRUE(a.faces == torus.faces);
  EXPECT_LE((a.vertices - torus.vertices).cwiseAbs().maxCoeff(), 0.01f);
  EXPECT_TRUE(a.vertices == Jittered(torus, 0.01f, 7).vertices);
  EXPECT_FALSE(a.vertices == Jittered(torus, 0.01f, 8).vertices);
  // The torus repeats each y coordinate 16 times; jittered, none repeat.
  std::set<float> ys;
  for (int i = 0; i < a.num_vertices(); ++i) ys.insert(a.vertices(i, 1));
  EXPECT_EQ(static_cast<int>(ys.size()), a.num_vertices());
}

}  // namespace
}  // namespace rigless::testing
