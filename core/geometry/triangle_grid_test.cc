#include "core/geometry/triangle_grid.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace rigless {
namespace {

using Eigen::Vector3f;

TEST(ClosestPointOnTriangleTest, CoversEveryRegion) {
  const Vector3f a(0, 0, 0), b(2, 0, 0), c(0, 2, 0);
  // Interior: straight above (0.5, 0.5).
  ClosestPoint in = ClosestPointOnTriangle({0.5f, 0.5f, 3}, a, b, c);
  EXPECT_NEAR(in.squared_distance, 9, 1e-5);
  EXPECT_TRUE(in.barycentric.isApprox(Vector3f(0.5f, 0.25f, 0.25f), 1e-6f)) << in.barycentric;
  // Vertex regions.
  EXPECT_TRUE(ClosestPointOnTriangle({-1, -1, 0}, a, b, c).barycentric.isApprox(Vector3f(1, 0, 0)));
  EXPECT_TRUE(ClosestPointOnTriangle({3, -1, 1}, a, b, c).barycentric.isApprox(Vector3f(0, 1, 0)));
  EXPECT_TRUE(ClosestPointOnTriangle({-1, 5, 0}, a, b, c).barycentric.isApprox(Vector3f(0, 0, 1)));
  // Edge regions: below ab, left of ac, beyond bc.
  ClosestPoint ab = ClosestPointOnTriangle({1.5f, -2, 0}, a, b, c);
  EXPECT_TRUE(ab.barycentric.isApprox(Vector3f(0.25f, 0.75f, 0), 1e-6f)) << ab.barycentric;
  EXPECT_NEAR(ab.squared_distance, 4, 1e-5);
  ClosestPoint ac = ClosestPointOnTriangle({-1, 1, 0}, a, b, c);
  EXPECT_TRUE(ac.barycentric.isApprox(Vector3f(0.5f, 0, 0.5f), 1e-6f)) << ac.barycentric;
  ClosestPoint bc = ClosestPointOnTriangle({2, 2, 0}, a, b, c);
  EXPECT_TRUE(bc.barycentric.isApprox(Vector3f(0, 0.5f, 0.5f), 1e-6f)) << bc.barycentric;
  EXPECT_NEAR(bc.squared_distance, 2, 1e-5);
}

TEST(ClosestPointOnTriangleTest, DegenerateTrianglesActAsSegments) {
  // Collinear corners and a triangle collapsed to a point.
  ClosestPoint line = ClosestPointOnTriangle({1, 1, 0}, {0, 0, 0}, {1, 0, 0}, {2, 0, 0});
  EXPECT_NEAR(line.squared_distance, 1, 1e-6);
  EXPECT_NEAR(line.barycentric.sum(), 1, 1e-6);
  EXPECT_GE(line.barycentric.minCoeff(), 0);
  ClosestPoint point = ClosestPointOnTriangle({0, 3, 4}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0});
  EXPECT_NEAR(point.squared_distance, 25, 1e-4);
  EXPECT_NEAR(point.barycentric.sum(), 1, 1e-6);
}

// A soup of small random triangles in a box, like the proxy of a character.
void RandomSoup(int count, uint32_t seed, Vertices& v, Faces& f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> pos(-1, 1), off(-0.05f, 0.05f);
  v.resize(3 * count, 3);
  f.resize(count, 3);
  for (int t = 0; t < count; ++t) {
    const Vector3f centre(pos(rng), 2 * pos(rng), 0.3f * pos(rng));
    for (int c = 0; c < 3; ++c) {
      v.row(3 * t + c) = (centre + Vector3f(off(rng), off(rng), off(rng))).transpose();
      f(t, c) = 3 * t + c;
    }
  }
}

TEST(TriangleGridTest, MatchesBruteForceInsideAndFarOutside) {
  Vertices v;
  Faces f;
  RandomSoup(2000, 1, v, f);
  const TriangleGrid grid(v, f, {});
  ASSERT_EQ(grid.num_triangles(), 2000);
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> near(-1.2f, 1.2f), far(-20, 20);
  for (int q = 0; q < 3000; ++q) {
    const Vector3f p = q % 3 == 0 ? Vector3f(far(rng), far(rng), far(rng))
                                  : Vector3f(near(rng), 2 * near(rng), near(rng));
    const ClosestPoint fast = grid.Nearest(p);
    const ClosestPoint slow = NearestTriangleBruteForce(v, f, {}, p);
    ASSERT_GE(fast.triangle, 0);
    EXPECT_NEAR(fast.squared_distance, slow.squared_distance, 1e-6f * (1 + slow.squared_distance))
        << "query " << q << " at " << p.transpose();
    EXPECT_NEAR(fast.barycentric.sum(), 1, 1e-6);
    EXPECT_GE(fast.barycentric.minCoeff(), 0);
  }
}

TEST(TriangleGridTest, SubsetReportsOriginalIndices) {
  Vertices v;
  Faces f;
  RandomSoup(100, 3, v, f);
  const std::vector<int32_t> odd = [] {
    std::vector<int32_t> ids;
    for (int t = 1; t < 100; t += 2) ids.push_back(t);
    return ids;
  }();
  const TriangleGrid grid(v, f, odd);
  // A point on even triangle 10 must be answered with an odd triangle.
  const Vector3f on_even = v.row(f(10, 0)).transpose();
  const ClosestPoint hit = grid.Nearest(on_even);
  EXPECT_EQ(hit.triangle % 2, 1);
  EXPECT_EQ(hit.triangle, NearestTriangleBruteForce(v, f, odd, on_even).triangle);
}

// Found by fuzz/draco_fuzzer: with corners near 7e31 every squared distance is infinite,
// and the search used to answer "no triangle" (-1), an index BuildProxy then used.
TEST(TriangleGridTest, InfiniteDistancesStillAnswerATriangle) {
  Vertices v(3, 3);
  v << 0, 7e28f, 1e24f, 7e31f, 0, 0, 0, 0.5f, 0;
  Faces f(1, 3);
  f << 0, 1, 2;
  const TriangleGrid grid(v, f, {});
  EXPECT_EQ(grid.Nearest(Vector3f(1, 2, 0)).triangle, 0);
  EXPECT_EQ(NearestTriangleBruteForce(v, f, {}, Vector3f(1, 2, 0)).triangle, 0);
}

TEST(TriangleGridTest, EmptyGridReturnsNoTriangle) {
  const TriangleGrid grid(Vertices(0, 3), Faces(0, 3), {});
  EXPECT_TRUE(grid.empty());
  EXPECT_EQ(grid.Nearest(Vector3f::Zero()).triangle, -1);
}

}  // namespace
}  // namespace rigless
