#include "core/skinning/rotation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <numbers>
#include <random>

namespace rigless {
namespace {

constexpr float kPi = std::numbers::pi_v<float>;

Eigen::Vector4f RandomQuaternion(std::mt19937& rng) {
  std::normal_distribution<float> g;
  return Eigen::Vector4f(g(rng), g(rng), g(rng), g(rng));
}

TEST(QuaternionToMatrixTest, MatchesAxisAngleForKnownRotation) {
  // 90° about +Z maps +X to +Y (right-handed).
  const float h = std::sqrt(0.5f);
  const Eigen::Matrix3f r = QuaternionToMatrix(Eigen::Vector4f(h, 0, 0, h));
  EXPECT_TRUE((r * Eigen::Vector3f::UnitX()).isApprox(Eigen::Vector3f::UnitY(), 1e-6f));
  EXPECT_TRUE((r * Eigen::Vector3f::UnitZ()).isApprox(Eigen::Vector3f::UnitZ(), 1e-6f));
}

TEST(QuaternionToMatrixTest, NormalisesAndIgnoresSign) {
  std::mt19937 rng(1);
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::Vector4f q = RandomQuaternion(rng);
    const Eigen::Matrix3f r = QuaternionToMatrix(q);
    EXPECT_NEAR(r.determinant(), 1.0f, 1e-5f);
    EXPECT_TRUE((r * r.transpose()).isIdentity(1e-5f));
    EXPECT_TRUE(QuaternionToMatrix(3.7f * q).isApprox(r, 1e-5f));
    EXPECT_TRUE(QuaternionToMatrix(-q).isApprox(r, 1e-5f));
    const Eigen::Quaternionf eigen_q(q[0], q[1], q[2], q[3]);
    EXPECT_TRUE(eigen_q.normalized().toRotationMatrix().isApprox(r, 1e-5f));
  }
}

TEST(QuaternionToMatrixTest, ZeroQuaternionIsIdentity) {
  EXPECT_TRUE(QuaternionToMatrix(Eigen::Vector4f::Zero()).isIdentity(0.0f));
  EXPECT_TRUE(QuaternionToMatrix(Eigen::Vector4f(1e-20f, 0, 0, 0)).isIdentity(0.0f));
}

TEST(QuaternionToMatrixTest, NanPropagates) {
  EXPECT_FALSE(QuaternionToMatrix(Eigen::Vector4f(NAN, 0, 0, 1)).allFinite());
}

TEST(MatrixToQuaternionTest, RoundTripsToCanonicalUnitQuaternion) {
  std::mt19937 rng(2);
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::Vector4f q = RandomQuaternion(rng);
    // Also exercise each Shepperd branch with one dominant component.
    if (trial < 8) q = Eigen::Vector4f::Unit(trial % 4) + 0.01f * q;
    const Eigen::Vector4f expected = CanonicalQuaternion(q.normalized());
    const Eigen::Vector4f got = MatrixToQuaternion(QuaternionToMatrix(q));
    EXPECT_NEAR(got.norm(), 1.0f, 1e-6f);
    EXPECT_GE(got[0], 0.0f);
    EXPECT_TRUE(got.isApprox(expected, 1e-5f)) << got.transpose() << " vs " << expected.transpose();
  }
}

TEST(MatrixToQuaternionTest, HalfTurnHasZeroWAndPositiveAxis) {
  // 180° about X: q = ±(0, 1, 0, 0); canonical picks +x.
  const Eigen::Matrix3f r = Eigen::Vector3f(1, -1, -1).asDiagonal();
  const Eigen::Vector4f q = MatrixToQuaternion(r);
  EXPECT_TRUE(q.isApprox(Eigen::Vector4f(0, 1, 0, 0), 1e-6f)) << q.transpose();
}

TEST(CanonicalQuaternionTest, PicksPositiveFirstNonZero) {
  EXPECT_EQ(CanonicalQuaternion(Eigen::Vector4f(-0.5f, 1, 2, 3)),
            Eigen::Vector4f(0.5f, -1, -2, -3));
  EXPECT_EQ(CanonicalQuaternion(Eigen::Vector4f(0.5f, -1, 2, 3)), Eigen::Vector4f(0.5f, -1, 2, 3));
  EXPECT_EQ(CanonicalQuaternion(Eigen::Vector4f(0, 0, -1, 2)), Eigen::Vector4f(0, 0, 1, -2));
  EXPECT_EQ(CanonicalQuaternion(Eigen::Vector4f(0, 0, 0, -1)), Eigen::Vector4f(0, 0, 0, 1));
}

TEST(RotationVectorToMatrixTest, MatchesAngleAxis) {
  std::mt19937 rng(3);
  std::normal_distribution<float> g(0.0f, 1.5f);
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::Vector3f v(g(rng), g(rng), g(rng));
    const Eigen::Matrix3f expected =
        Eigen::AngleAxisd(v.cast<double>().norm(), v.cast<double>().normalized())
            .toRotationMatrix()
            .cast<float>();
    EXPECT_TRUE(RotationVectorToMatrix(v).isApprox(expected, 1e-6f));
  }
  const Eigen::Matrix3f half_turn = RotationVectorToMatrix(Eigen::Vector3f(0, kPi, 0));
  EXPECT_TRUE(half_turn.isApprox(Eigen::Matrix3f(Eigen::Vector3f(-1, 1, -1).asDiagonal()), 1e-6f));
}

TEST(RotationVectorToMatrixTest, SmallAnglesAreAccurate) {
  EXPECT_TRUE(RotationVectorToMatrix(Eigen::Vector3f::Zero()).isIdentity(0.0f));
  // Off-diagonal entries carry the angle; compare them to double precision
  // (a float sin θ / θ would be off by ~1e-7 relative here).
  const Eigen::Vector3f v(1e-6f, -2e-6f, 3e-6f);
  const Eigen::Vector3d vd = v.cast<double>();
  const Eigen::Matrix3d expected = Eigen::AngleAxisd(vd.norm(), vd.normalized()).toRotationMatrix();
  const Eigen::Matrix3f r = RotationVectorToMatrix(v);
  for (int a = 0; a < 3; ++a) {
    for (int b = 0; b < 3; ++b) {
      if (a != b) {
        EXPECT_NEAR(r(a, b), expected(a, b), 1e-13) << a << "," << b;
      }
    }
  }
  // Just below and above the switch to the series both formulas are exact.
  const Eigen::Vector3d axis = Eigen::Vector3d(1, 2, 2) / 3.0;
  for (const double angle : {0.99e-4, 1.01e-4}) {
    const Eigen::Matrix3f expected =
        Eigen::AngleAxisd(angle, axis).toRotationMatrix().cast<float>();
    const Eigen::Matrix3f got = RotationVectorToMatrix((angle * axis).cast<float>());
    EXPECT_LT((got - expected).cwiseAbs().maxCoeff(), 1e-7f) << angle;
  }
}

}  // namespace
}  // namespace rigless
