// The matrix types rigless passes between its layers, in one place. All are row-major: a
// row is one vertex, part, edge or frame, so a buffer has the interleaved layout of the
// wire formats, the file formats, the weights file and a numpy array of the same shape.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace rigless {

// Rows × Cols, row-major; Cols is Eigen::Dynamic or a fixed width.
template <typename Scalar, int Cols>
using RowMatrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Cols, Eigen::RowMajor>;

using RowMatrixXf = RowMatrix<float, Eigen::Dynamic>;
using RowMatrixXi = RowMatrix<int32_t, Eigen::Dynamic>;

// N×3 vertex positions, row i = vertex i (x, y, z).
using Vertices = RowMatrix<float, 3>;
// M×3 vertex indices of triangles, counter-clockwise seen from outside.
using Faces = RowMatrix<int32_t, 3>;
// E×2 directed edges, row e = (src, dst).
using EdgeList = RowMatrix<int32_t, 2>;
// N×6 network input, row i = [x, y, z, n_x, n_y, n_z] (the first layer's input).
using VertexFeatureMatrix = RowMatrix<float, 6>;

// N×K skinning weights, row i = vertex i (each row on the simplex when it comes from the
// network's softmax): the layout of the network output and of a numpy (N, K) array.
using DenseWeights = RowMatrixXf;
// K×3 part centres, row k = C_k.
using PartCentres = RowMatrix<float, 3>;
// K×7 encoded part transforms, row k = [t_x, t_y, t_z, q_w, q_x, q_y, q_z]: translation and
// unit quaternion (w, x, y, z), what the decoder predicts (docs/network.md).
using PartTransformVectors = RowMatrix<float, 7>;

// BVH channel values, one row per frame, one column per channel (joints' channels
// concatenated in joint order); positions in file units, rotations in degrees.
using BvhFrames = RowMatrixXf;

}  // namespace rigless
