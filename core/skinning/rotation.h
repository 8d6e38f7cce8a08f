// Rotation representations used by the articulation model (docs/network.md).
//
// Quaternions are stored as Eigen::Vector4f in the order (w, x, y, z), the
// order of the [t(3), q(4)] part-transform encoding the network predicts.
// Rotation matrices act on column vectors: p' = R p.
//
// All functions are pure and thread-safe.
#pragma once

#include <Eigen/Core>

namespace rigless {

// Quaternion (w, x, y, z) -> rotation matrix. The quaternion need not be unit
// length: it is normalised first, so any non-zero multiple of a quaternion
// (including its negation) gives the same matrix. A quaternion whose norm is
// below kMinQuaternionNorm (the network can predict one) has no direction and
// returns the identity. Non-finite input gives non-finite output.
Eigen::Matrix3f QuaternionToMatrix(const Eigen::Vector4f& q_wxyz);

// Norm below which QuaternionToMatrix treats a quaternion as zero.
inline constexpr float kMinQuaternionNorm = 1e-12f;

// Rotation matrix -> unit quaternion (w, x, y, z) in canonical form (see
// CanonicalQuaternion). `r` should be a rotation (orthonormal, det +1); for a
// slightly non-orthonormal matrix the result is the nearest-rotation-like
// quaternion of Shepperd's method, normalised.
Eigen::Vector4f MatrixToQuaternion(const Eigen::Matrix3f& r);

// q and -q are the same rotation. The canonical representative has w > 0; for
// w == 0 the first non-zero of (x, y, z) is positive. The norm is unchanged.
Eigen::Vector4f CanonicalQuaternion(const Eigen::Vector4f& q_wxyz);

// Rotation vector (axis * angle in radians, right-handed) -> rotation matrix
// (Rodrigues' formula). Exact to float precision for all angles, including
// near zero, where a series expansion replaces the division by the angle.
Eigen::Matrix3f RotationVectorToMatrix(const Eigen::Vector3f& rotation_vector);

}  // namespace rigless
