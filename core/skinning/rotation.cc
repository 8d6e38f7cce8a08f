#include "core/skinning/rotation.h"

#include <cmath>

namespace rigless {

Eigen::Matrix3f QuaternionToMatrix(const Eigen::Vector4f& q_wxyz) {
  // Computed in double so that the normalisation of a badly scaled prediction
  // does not cost precision in the matrix.
  const Eigen::Vector4d q = q_wxyz.cast<double>();
  const double norm = q.norm();
  if (!(norm >= kMinQuaternionNorm)) {
    if (std::isnan(norm)) return Eigen::Matrix3f::Constant(std::nanf(""));
    return Eigen::Matrix3f::Identity();
  }
  const Eigen::Vector4d u = q / norm;
  const double w = u[0], x = u[1], y = u[2], z = u[3];
  Eigen::Matrix3d r;
  r << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),  //
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),   //
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return r.cast<float>();
}

Eigen::Vector4f MatrixToQuaternion(const Eigen::Matrix3f& rf) {
  // Shepperd's method: pick the largest of the four squared components to
  // divide by, so that no branch divides by a small number.
  const Eigen::Matrix3d r = rf.cast<double>();
  const double trace = r.trace();
  Eigen::Vector4d q;
  if (trace >= r(0, 0) && trace >= r(1, 1) && trace >= r(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + trace);  // 4w
    q << 0.25 * s, (r(2, 1) - r(1, 2)) / s, (r(0, 2) - r(2, 0)) / s, (r(1, 0) - r(0, 1)) / s;
  } else if (r(0, 0) >= r(1, 1) && r(0, 0) >= r(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + r(0, 0) - r(1, 1) - r(2, 2));  // 4x
    q << (r(2, 1) - r(1, 2)) / s, 0.25 * s, (r(0, 1) + r(1, 0)) / s, (r(0, 2) + r(2, 0)) / s;
  } else if (r(1, 1) >= r(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + r(1, 1) - r(0, 0) - r(2, 2));  // 4y
    q << (r(0, 2) - r(2, 0)) / s, (r(0, 1) + r(1, 0)) / s, 0.25 * s, (r(1, 2) + r(2, 1)) / s;
  } else {
    const double s = 2.0 * std::sqrt(1.0 + r(2, 2) - r(0, 0) - r(1, 1));  // 4z
    q << (r(1, 0) - r(0, 1)) / s, (r(0, 2) + r(2, 0)) / s, (r(1, 2) + r(2, 1)) / s, 0.25 * s;
  }
  q.normalize();
  return CanonicalQuaternion(q.cast<float>());
}

Eigen::Vector4f CanonicalQuaternion(const Eigen::Vector4f& q_wxyz) {
  for (int i = 0; i < 4; ++i) {
    if (q_wxyz[i] > 0) return q_wxyz;
    if (q_wxyz[i] < 0) return -q_wxyz;
  }
  return q_wxyz;
}

Eigen::Matrix3f RotationVectorToMatrix(const Eigen::Vector3f& rotation_vector) {
  const Eigen::Vector3d v = rotation_vector.cast<double>();
  const double theta2 = v.squaredNorm();
  const double theta = std::sqrt(theta2);
  // R = I + a K + b K², K = [v]_x, a = sin θ / θ, b = (1 − cos θ) / θ².
  double a, b;
  if (theta < 1e-4) {
    // Taylor series; the next terms are below double precision at this angle.
    a = 1.0 - theta2 / 6.0;
    b = 0.5 - theta2 / 24.0;
  } else {
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / theta2;
  }
  Eigen::Matrix3d k;
  k << 0, -v.z(), v.y(),  //
      v.z(), 0, -v.x(),   //
      -v.y(), v.x(), 0;
  const Eigen::Matrix3d r = Eigen::Matrix3d::Identity() + a * k + b * k * k;
  return r.cast<float>();
}

}  // namespace rigless
