#include "core/preprocess/normalize.h"

#include "absl/strings/str_cat.h"

namespace rigless {

absl::StatusOr<Normalization> ComputeNormalization(const Vertices& rest) {
  if (rest.rows() == 0) {
    return absl::InvalidArgumentError("cannot normalise a rest mesh with no vertices");
  }
  if (!rest.allFinite()) {
    return absl::InvalidArgumentError("rest mesh has non-finite vertex coordinates");
  }
  const Eigen::RowVector3f lo = rest.colwise().minCoeff();
  const Eigen::RowVector3f hi = rest.colwise().maxCoeff();
  const Eigen::RowVector3f extent = hi - lo;
  const float height = extent.y();
  if (!(height > kMinRelativeHeight * extent.maxCoeff())) {
    return absl::InvalidArgumentError(absl::StrCat(
        "rest mesh has height (Y extent) ", height, " with extents X ", extent.x(), ", Y ",
        extent.y(), ", Z ", extent.z(),
        "; normalisation divides by the height, so the mesh must extend along +Y (Y up)"));
  }
  Normalization n;
  // The midpoint in double: (lo + hi) / 2 in float can round differently from
  // Python's float64 arithmetic on the same floats.
  n.centre = ((lo.cast<double>() + hi.cast<double>()) * 0.5).transpose().cast<float>();
  n.scale = height;
  return n;
}

Vertices Normalize(const Vertices& vertices, const Normalization& normalization) {
  return (vertices.rowwise() - normalization.centre.transpose()) / normalization.scale;
}

Vertices Denormalize(const Vertices& vertices, const Normalization& normalization) {
  return (vertices * normalization.scale).rowwise() + normalization.centre.transpose();
}

}  // namespace rigless
