// Normalisation of a character into the network's frame (docs/network.md):
// subtract the rest mesh's bounding-box centre, divide by its height (Y
// extent). Posed frames of a mesh use their REST mesh's normalisation, so that
// motion is not normalised away.
//
// Pure functions; thread-safe.
#pragma once

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

// v_normalised = (v − centre) / scale. In the normalised frame the rest mesh's
// bounding box is centred on the origin and exactly 1 tall.
struct Normalization {
  Eigen::Vector3f centre = Eigen::Vector3f::Zero();  // bounding-box centre, asset units
  float scale = 1.0f;                                // Y extent (height), asset units, > 0

  // centre 0, scale 1: for vertices that are already normalised.
  static Normalization Identity() { return {}; }
};

// A rest mesh whose height is at most this fraction of its largest extent is
// rejected: it is flat in Y (lying down, or a wrong up axis), and dividing by
// its height would blow it up.
inline constexpr float kMinRelativeHeight = 1e-6f;

// The normalisation of a rest mesh (N×3, asset units).
// Errors: InvalidArgument if there are no vertices, a coordinate is not
// finite, or the height is zero or ≤ kMinRelativeHeight × the largest extent
// (the message gives the extents, so a wrong up axis is easy to spot).
absl::StatusOr<Normalization> ComputeNormalization(const Vertices& rest);

// (v − centre) / scale for every row; N×3 in, N×3 out.
Vertices Normalize(const Vertices& vertices, const Normalization& normalization);

// The inverse: v · scale + centre (back to asset units).
Vertices Denormalize(const Vertices& vertices, const Normalization& normalization);

}  // namespace rigless
