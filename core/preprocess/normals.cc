#include "core/preprocess/normals.h"

#include <Eigen/Geometry>

#include "absl/strings/str_cat.h"

namespace rigless {

absl::StatusOr<Vertices> VertexNormals(const Vertices& vertices, const Faces& faces) {
  const int n = static_cast<int>(vertices.rows());
  const int m = static_cast<int>(faces.rows());
  for (int f = 0; f < m; ++f) {
    for (int c = 0; c < 3; ++c) {
      const int32_t v = faces(f, c);
      if (v < 0 || v >= n) {
        return absl::InvalidArgumentError(
            absl::StrCat("face ", f, " has vertex index ", v, " outside [0, ", n, ")"));
      }
    }
  }
  // Double accumulation: a vertex of a 100-face fan sums 100 unit vectors.
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> sum =
      Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>::Zero(n, 3);
  for (int f = 0; f < m; ++f) {
    const Eigen::Vector3d a = vertices.row(faces(f, 0)).cast<double>().transpose();
    const Eigen::Vector3d e1 = vertices.row(faces(f, 1)).cast<double>().transpose() - a;
    const Eigen::Vector3d e2 = vertices.row(faces(f, 2)).cast<double>().transpose() - a;
    const Eigen::Vector3d cross = e1.cross(e2);
    const double length = cross.norm();
    // |e1 × e2| = |e1||e2| sin(angle at a); also catches zero-length edges.
    if (!(length > 1e-12 * e1.norm() * e2.norm()) || length == 0) continue;
    const Eigen::RowVector3d unit = (cross / length).transpose();
    for (int c = 0; c < 3; ++c) sum.row(faces(f, c)) += unit;
  }
  Vertices normals(n, 3);
  for (int i = 0; i < n; ++i) {
    const double length = sum.row(i).norm();
    if (length > 1e-6) {
      normals.row(i) = (sum.row(i) / length).cast<float>();
    } else {
      normals.row(i).setZero();
    }
  }
  return normals;
}

}  // namespace rigless
