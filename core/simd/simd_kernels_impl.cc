// The kernels of simd_kernels.h. core/model/CMakeLists.txt compiles this file once per
// instruction set with RIGLESS_SIMD_NS (the namespace of the copy's table) and, for the
// non-baseline copies, RIGLESS_SIMD_EIGEN_NS: Eigen's namespace is renamed by the
// preprocessor so that no Eigen template instantiated here under AVX flags can be merged
// by the linker with the baseline instantiation of the same name.
#ifdef RIGLESS_SIMD_EIGEN_NS
#define Eigen RIGLESS_SIMD_EIGEN_NS
#endif
#include <Eigen/Core>
#include <algorithm>
#include <cstddef>

#include "core/simd/simd_kernels.h"

#ifndef RIGLESS_SIMD_NS
#error "compile with -DRIGLESS_SIMD_NS=<isa> (see core/model/CMakeLists.txt)"
#endif
#define RIGLESS_SIMD_STR2(x) #x
#define RIGLESS_SIMD_STR(x) RIGLESS_SIMD_STR2(x)

namespace rigless::simd::RIGLESS_SIMD_NS {
namespace {

using Matrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Map = Eigen::Map<Matrix, 0, Eigen::OuterStride<>>;
using ConstMap = Eigen::Map<const Matrix, 0, Eigen::OuterStride<>>;
using Row = Eigen::Map<const Eigen::RowVectorXf>;

Map View(const MatrixView& m) {
  return Map(m.data, m.rows, m.cols, Eigen::OuterStride<>(m.stride));
}
ConstMap View(const ConstMatrixView& m) {
  return ConstMap(m.data, m.rows, m.cols, Eigen::OuterStride<>(m.stride));
}
ConstMap Dense(const float* data, int rows, int cols) {
  return ConstMap(data, rows, cols, Eigen::OuterStride<>(cols));
}
Map Dense(float* data, int rows, int cols) {
  return Map(data, rows, cols, Eigen::OuterStride<>(cols));
}

void DenseForward(const DenseArgs& a) {
  const ConstMap x = View(a.x);
  Map y = View(a.y);
  const int out = a.y.cols;
  y.noalias() = x * Dense(a.weight_t, a.x.cols, out);
  const Row bias(a.bias, out);
  if (a.scale != nullptr) {
    const Row scale(a.scale, out), shift(a.shift, out);
    for (Eigen::Index r = 0; r < y.rows(); ++r) {
      y.row(r).array() =
          (y.row(r).array() + bias.array()).max(0.0f) * scale.array() + shift.array();
    }
  } else {
    y.rowwise() += bias;
  }
}

void EdgeConvForward(const EdgeConvArgs& a) {
  const ConstMap x = View(a.x);
  const int n = a.x.rows;
  const int c = a.c_out;
  Map receiver = Dense(a.receiver, n, c);
  Map sender = Dense(a.sender, n, c);
  receiver.noalias() = x * Dense(a.receiver_t, a.x.cols, c);
  receiver.rowwise() += Row(a.bias0, c);
  sender.noalias() = x * Dense(a.sender_t, a.x.cols, c);
  const int32_t* offsets = a.row_offsets;
  const ConstMap lin1 = Dense(a.lin1_t, c, c);
  int v0 = 0;
  while (v0 < n) {
    // Consecutive receivers whose edges fit one block (at least one receiver).
    int v1 = v0 + 1;
    while (v1 < n && offsets[v1 + 1] - offsets[v0] <= a.block_rows) ++v1;
    const int e0 = offsets[v0];
    const int rows = offsets[v1] - e0;
    // Plain loops over the channels rather than Eigen row expressions: rows are only 32–256
    // floats, and per-row expression set-up cost as much as the arithmetic.
    for (int i = v0; i < v1; ++i) {
      const float* ri = a.receiver + static_cast<size_t>(i) * c;
      for (int e = offsets[i]; e < offsets[i + 1]; ++e) {
        const float* sj = a.sender + static_cast<size_t>(a.neighbours[e]) * c;
        float* h = a.hidden + static_cast<size_t>(e - e0) * c;
        for (int k = 0; k < c; ++k)
          h[k] = std::max(ri[k] + sj[k], 0.0f) * a.scale0[k] + a.shift0[k];
      }
    }
    Dense(a.messages, rows, c).noalias() = Dense(a.hidden, rows, c) * lin1;
    for (int i = v0; i < v1; ++i) {
      float* o = a.out.data + static_cast<size_t>(i) * a.out.stride;
      for (int e = offsets[i]; e < offsets[i + 1]; ++e) {
        const float* m = a.messages + static_cast<size_t>(e - e0) * c;
        if (e == offsets[i]) {
          for (int k = 0; k < c; ++k)
            o[k] = std::max(m[k] + a.bias1[k], 0.0f) * a.scale1[k] + a.shift1[k];
        } else {
          for (int k = 0; k < c; ++k) {
            o[k] = std::max(o[k], std::max(m[k] + a.bias1[k], 0.0f) * a.scale1[k] + a.shift1[k]);
          }
        }
      }
    }
    v0 = v1;
  }
}

void TransposedProduct(const ConstMatrixView& a, const ConstMatrixView& b, const MatrixView& c) {
  View(c).noalias() = View(a).transpose() * View(b);
}

// The 16 floats of a 4×4 affine as one Eigen fixed-size vector: one AVX-512 register (two
// AVX2, four SSE2 ones) per blend step. Four vertices are blended side by side because one
// vertex's k steps form a chain of dependent multiply-adds: one at a time, 100k vertices ×
// 8 influences took 1.44 ms in every copy (latency-bound); plain loops over the 16 floats
// were worse, 2.5 ms (GCC 12 dropped the unused last row and then vectorised nothing).
void BlendAffines(const BlendAffinesArgs& a) {
  using Affine = Eigen::Matrix<float, 16, 1>;
  using AffineMap = Eigen::Map<const Affine>;  // unaligned: the caller's buffer
  constexpr int kLanes = 4;
  const int k = a.influences;
  const auto part = [&](int vertex, int j) {
    return AffineMap(a.affines + 16 * static_cast<ptrdiff_t>(a.parts[vertex * k + j]));
  };
  const auto weight = [&](int vertex, int j) { return a.weights[vertex * k + j]; };
  const auto apply = [&](const Affine& m, int vertex) {
    const float* v = a.rest + 3 * static_cast<ptrdiff_t>(vertex);
    const Eigen::Vector4f out =
        m.segment<4>(0) * v[0] + m.segment<4>(4) * v[1] + m.segment<4>(8) * v[2] + m.segment<4>(12);
    float* o = a.out + 3 * static_cast<ptrdiff_t>(vertex);
    o[0] = out[0];
    o[1] = out[1];
    o[2] = out[2];
  };
  int i = 0;
  for (; i + kLanes <= a.vertices; i += kLanes) {
    Affine m[kLanes];
    for (int l = 0; l < kLanes; ++l) m[l] = weight(i + l, 0) * part(i + l, 0);
    for (int j = 1; j < k; ++j) {
      for (int l = 0; l < kLanes; ++l) m[l].noalias() += weight(i + l, j) * part(i + l, j);
    }
    for (int l = 0; l < kLanes; ++l) apply(m[l], i + l);
  }
  for (; i < a.vertices; ++i) {
    Affine m = weight(i, 0) * part(i, 0);
    for (int j = 1; j < k; ++j) m.noalias() += weight(i, j) * part(i, j);
    apply(m, i);
  }
}

}  // namespace

extern const KernelTable kTable;
const KernelTable kTable{RIGLESS_SIMD_STR(RIGLESS_SIMD_NS), &DenseForward, &EdgeConvForward,
                         &TransposedProduct, &BlendAffines};

}  // namespace rigless::simd::RIGLESS_SIMD_NS
