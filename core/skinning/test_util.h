// Synthetic articulated data for the skinning tests (test-only, header-only).
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <random>

#include "core/geometry/mesh.h"
#include "core/skinning/articulation.h"
#include "core/skinning/rotation.h"

namespace rigless::skinning_testing {

// n points in a character-sized box (x ±0.25, y 0..1, z ±0.1: a normalised
// mesh is 1 tall).
inline Vertices RandomPoints(int n, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  Vertices v(n, 3);
  for (int i = 0; i < n; ++i) {
    v.row(i) << 0.5f * u(rng) - 0.25f, u(rng), 0.2f * u(rng) - 0.1f;
  }
  return v;
}

// Softmax skinning weights that look like a trained predictor's: each vertex
// is dominated by its 1–3 nearest of k part seeds (Gaussian logits of width
// sigma), with a long tail over every other part.
inline DenseWeights RealisticWeights(const Vertices& v, int k, float sigma, std::mt19937& rng) {
  const Vertices seeds = RandomPoints(k, rng);
  DenseWeights w(v.rows(), k);
  for (int i = 0; i < v.rows(); ++i) {
    for (int p = 0; p < k; ++p) {
      w(i, p) = -(v.row(i) - seeds.row(p)).squaredNorm() / (2 * sigma * sigma);
    }
    const float top = w.row(i).maxCoeff();
    w.row(i) = (w.row(i).array() - top).exp();
    w.row(i) /= w.row(i).sum();
  }
  return w;
}

inline Eigen::Matrix3f RandomRotation(std::mt19937& rng, float stddev_rad) {
  std::normal_distribution<float> g(0.0f, stddev_rad);
  return RotationVectorToMatrix(Eigen::Vector3f(g(rng), g(rng), g(rng)));
}

// K random part transforms: rotation vectors ~ N(0, rot_std²) per axis,
// translations ~ N(0, trans_std²) per axis.
inline PartTransforms RandomTransforms(int k, float rot_std, float trans_std, std::mt19937& rng) {
  std::normal_distribution<float> g(0.0f, trans_std);
  PartTransforms t = PartTransforms::Identity(k);
  for (int p = 0; p < k; ++p) {
    t.rotations[p] = RandomRotation(rng, rot_std);
    t.translations[p] = Eigen::Vector3f(g(rng), g(rng), g(rng));
  }
  return t;
}

}  // namespace rigless::skinning_testing
