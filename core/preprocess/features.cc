#include "core/preprocess/features.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "core/base/status_macros.h"
#include "core/preprocess/normals.h"

namespace rigless {

absl::StatusOr<VertexFeatureMatrix> VertexFeatures(const Vertices& vertices, const Faces& faces,
                                                   const Normalization& normalization) {
  if (!(normalization.scale > 0) || !std::isfinite(normalization.scale)) {
    return absl::InvalidArgumentError(
        absl::StrCat("normalisation scale must be positive and finite, got ", normalization.scale));
  }
  // Normals are invariant to translation and positive uniform scaling, so
  // they are computed on the input directly.
  RIGLESS_ASSIGN_OR_RETURN(const Vertices normals, VertexNormals(vertices, faces));
  VertexFeatureMatrix features(vertices.rows(), 6);
  features.leftCols<3>() = Normalize(vertices, normalization);
  features.rightCols<3>() = normals;
  return features;
}

}  // namespace rigless
