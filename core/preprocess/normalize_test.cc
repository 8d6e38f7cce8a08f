#include "core/preprocess/normalize.h"

#include <gtest/gtest.h>

#include <cmath>

namespace rigless {
namespace {

Vertices Box() {
  Vertices v(4, 3);
  v << -1, 10, 3,  //
      3, 12, 4,    //
      0, 14, 5,    //
      1, 11, 7;
  return v;
}

TEST(NormalizationTest, BoundingBoxCentreAndHeight) {
  const absl::StatusOr<Normalization> n = ComputeNormalization(Box());
  ASSERT_TRUE(n.ok()) << n.status();
  EXPECT_EQ(n->centre, Eigen::Vector3f(1, 12, 5));
  EXPECT_EQ(n->scale, 4.0f);
  const Vertices v = Normalize(Box(), *n);
  EXPECT_FLOAT_EQ(v.col(1).maxCoeff() - v.col(1).minCoeff(), 1.0f);
  for (int a = 0; a < 3; ++a) {
    EXPECT_FLOAT_EQ(v.col(a).maxCoeff() + v.col(a).minCoeff(), 0.0f) << "axis " << a;
  }
  EXPECT_TRUE(v.row(0).isApprox(Eigen::RowVector3f(-0.5f, -0.5f, -0.5f)));
}

TEST(NormalizationTest, DenormalizeInvertsNormalize) {
  const Normalization n = *ComputeNormalization(Box());
  const Vertices back = Denormalize(Normalize(Box(), n), n);
  EXPECT_LT((back - Box()).cwiseAbs().maxCoeff(), 1e-5f);
}

TEST(NormalizationTest, PosedFramesKeepTheRestScale) {
  // A frame that reaches higher than the rest pose is not squeezed back to 1.
  const Normalization rest = *ComputeNormalization(Box());
  Vertices posed = Box();
  posed(2, 1) = 18;  // the top vertex raised by one rest height
  const Vertices v = Normalize(posed, rest);
  EXPECT_FLOAT_EQ(v(2, 1), 1.5f);
}

TEST(NormalizationTest, IdentityChangesNothing) {
  EXPECT_EQ(Normalize(Box(), Normalization::Identity()), Box());
}

TEST(NormalizationTest, RejectsFlatEmptyAndNonFiniteMeshes) {
  Vertices flat = Box();
  flat.col(1).setConstant(2.0f);  // lying in the XZ plane: a Z-up asset, say
  const absl::StatusOr<Normalization> n = ComputeNormalization(flat);
  EXPECT_EQ(n.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(n.status().message().find("Y up"), std::string::npos) << n.status();
  Vertices nearly_flat = flat;
  nearly_flat(0, 1) += 1e-7f;
  EXPECT_FALSE(ComputeNormalization(nearly_flat).ok());
  EXPECT_FALSE(ComputeNormalization(Vertices(0, 3)).ok());
  EXPECT_FALSE(ComputeNormalization(Vertices::Ones(1, 3)).ok());  // a single point
  Vertices nan = Box();
  nan(1, 2) = NAN;
  EXPECT_FALSE(ComputeNormalization(nan).ok());
}

}  // namespace
}  // namespace rigless
