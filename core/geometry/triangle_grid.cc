#include "core/geometry/triangle_grid.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

namespace rigless {
namespace {

// Closest point on segment a-b as the weight t of b (point = a + t (b - a)).
float SegmentParameter(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                       const Eigen::Vector3f& b) {
  const Eigen::Vector3f ab = b - a;
  const float len2 = ab.squaredNorm();
  if (!(len2 > 0)) return 0;
  return std::clamp((p - a).dot(ab) / len2, 0.0f, 1.0f);
}

ClosestPoint FromBarycentric(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                             const Eigen::Vector3f& b, const Eigen::Vector3f& c, float u, float v,
                             float w) {
  ClosestPoint out;
  out.barycentric = Eigen::Vector3f(u, v, w);
  out.squared_distance = (p - (u * a + v * b + w * c)).squaredNorm();
  return out;
}

// For zero-area triangles the region tests below divide by zero; the closest
// point is then on one of the edges.
ClosestPoint ClosestPointOnEdges(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                                 const Eigen::Vector3f& b, const Eigen::Vector3f& c) {
  const float t_ab = SegmentParameter(p, a, b);
  const float t_bc = SegmentParameter(p, b, c);
  const float t_ca = SegmentParameter(p, c, a);
  ClosestPoint best = FromBarycentric(p, a, b, c, 1 - t_ab, t_ab, 0);
  ClosestPoint on_bc = FromBarycentric(p, a, b, c, 0, 1 - t_bc, t_bc);
  if (on_bc.squared_distance < best.squared_distance) best = on_bc;
  ClosestPoint on_ca = FromBarycentric(p, a, b, c, t_ca, 0, 1 - t_ca);
  if (on_ca.squared_distance < best.squared_distance) best = on_ca;
  return best;
}

}  // namespace

// Region tests over the triangle's Voronoi regions (vertex, edge, interior),
// as in Ericson, "Real-Time Collision Detection", §5.1.5.
ClosestPoint ClosestPointOnTriangle(const Eigen::Vector3f& p, const Eigen::Vector3f& a,
                                    const Eigen::Vector3f& b, const Eigen::Vector3f& c) {
  const Eigen::Vector3f ab = b - a, ac = c - a, ap = p - a;
  const float d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return FromBarycentric(p, a, b, c, 1, 0, 0);
  const Eigen::Vector3f bp = p - b;
  const float d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return FromBarycentric(p, a, b, c, 0, 1, 0);
  const float vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0 && d1 - d3 > 0) {
    const float v = d1 / (d1 - d3);
    return FromBarycentric(p, a, b, c, 1 - v, v, 0);
  }
  const Eigen::Vector3f cp = p - c;
  const float d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return FromBarycentric(p, a, b, c, 0, 0, 1);
  const float vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0 && d2 - d6 > 0) {
    const float w = d2 / (d2 - d6);
    return FromBarycentric(p, a, b, c, 1 - w, 0, w);
  }
  const float va = d3 * d6 - d5 * d4;
  if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0 && (d4 - d3) + (d5 - d6) > 0) {
    const float w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    return FromBarycentric(p, a, b, c, 0, 1 - w, w);
  }
  const float sum = va + vb + vc;
  if (!(sum > 0) || !std::isfinite(sum)) return ClosestPointOnEdges(p, a, b, c);
  // Rounding can push an interior point's weights just below zero.
  float v = std::max(vb / sum, 0.0f), w = std::max(vc / sum, 0.0f);
  float u = std::max(1 - v - w, 0.0f);
  const float total = u + v + w;
  return FromBarycentric(p, a, b, c, u / total, v / total, w / total);
}

ClosestPoint NearestTriangleBruteForce(const Vertices& vertices, const Faces& faces,
                                       std::span<const int32_t> triangles,
                                       const Eigen::Vector3f& p) {
  ClosestPoint best;
  best.squared_distance = std::numeric_limits<float>::infinity();
  const int count = triangles.empty() ? faces.rows() : static_cast<int>(triangles.size());
  for (int k = 0; k < count; ++k) {
    const int32_t t = triangles.empty() ? k : triangles[k];
    ClosestPoint c = ClosestPointOnTriangle(p, vertices.row(faces(t, 0)).transpose(),
                                            vertices.row(faces(t, 1)).transpose(),
                                            vertices.row(faces(t, 2)).transpose());
    // The first triangle is taken even at an infinite or NaN distance (coordinates near
    // FLT_MAX), so a non-empty set never answers "none".
    if (best.triangle < 0 || c.squared_distance < best.squared_distance) {
      best = c;
      best.triangle = t;
    }
  }
  if (best.triangle < 0) best.squared_distance = 0;
  return best;
}

TriangleGrid::TriangleGrid(const Vertices& vertices, const Faces& faces,
                           std::span<const int32_t> triangles) {
  const int n = triangles.empty() ? faces.rows() : static_cast<int>(triangles.size());
  if (n == 0) return;
  triangle_ids_.resize(n);
  corners_.resize(static_cast<size_t>(n) * 9);
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  Eigen::Vector3f hi = -lo;
  double size_sum = 0;
  for (int k = 0; k < n; ++k) {
    const int32_t t = triangles.empty() ? k : triangles[k];
    triangle_ids_[k] = t;
    Eigen::Vector3f tlo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
    Eigen::Vector3f thi = -tlo;
    for (int c = 0; c < 3; ++c) {
      const Eigen::Vector3f v = vertices.row(faces(t, c)).transpose();
      std::copy(v.data(), v.data() + 3, &corners_[9 * k + 3 * c]);
      tlo = tlo.cwiseMin(v);
      thi = thi.cwiseMax(v);
    }
    lo = lo.cwiseMin(tlo);
    hi = hi.cwiseMax(thi);
    size_sum += (thi - tlo).maxCoeff();
  }
  origin_ = lo;
  const Eigen::Vector3f extent = hi - lo;
  // Cells about as large as an average triangle keep both the number of
  // triangles per cell and the number of cells per triangle small.
  cell_size_ = static_cast<float>(size_sum / n);
  const float min_cell = std::max(extent.maxCoeff(), 1e-20f) / 1024;
  cell_size_ = std::max(cell_size_, min_cell);
  const double max_cells = std::max(4096.0, 4.0 * n);
  for (;;) {
    double cells = 1;
    for (int a = 0; a < 3; ++a) {
      dims_[a] = std::max(1, static_cast<int>(std::ceil(extent[a] / cell_size_)));
      cells *= dims_[a];
    }
    if (cells <= max_cells) break;
    cell_size_ *= static_cast<float>(std::cbrt(cells / max_cells) * 1.01);
  }

  auto cell_range = [&](int k, int lo_cell[3], int hi_cell[3]) {
    for (int a = 0; a < 3; ++a) {
      float mn = corners_[9 * k + a], mx = mn;
      for (int c = 1; c < 3; ++c) {
        mn = std::min(mn, corners_[9 * k + 3 * c + a]);
        mx = std::max(mx, corners_[9 * k + 3 * c + a]);
      }
      lo_cell[a] = std::clamp(static_cast<int>((mn - origin_[a]) / cell_size_), 0, dims_[a] - 1);
      hi_cell[a] = std::clamp(static_cast<int>((mx - origin_[a]) / cell_size_), 0, dims_[a] - 1);
    }
  };
  const int num_cells = dims_[0] * dims_[1] * dims_[2];
  cell_start_.assign(num_cells + 1, 0);
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<int32_t> fill;
    if (pass == 1) {
      for (int i = 0; i < num_cells; ++i) cell_start_[i + 1] += cell_start_[i];
      cell_items_.resize(cell_start_[num_cells]);
      fill.assign(cell_start_.begin(), cell_start_.end() - 1);
    }
    for (int k = 0; k < n; ++k) {
      int lc[3], hc[3];
      cell_range(k, lc, hc);
      for (int z = lc[2]; z <= hc[2]; ++z) {
        for (int y = lc[1]; y <= hc[1]; ++y) {
          for (int x = lc[0]; x <= hc[0]; ++x) {
            const int cell = CellIndex(x, y, z);
            if (pass == 0) {
              ++cell_start_[cell + 1];
            } else {
              cell_items_[fill[cell]++] = k;
            }
          }
        }
      }
    }
  }
}

void TriangleGrid::VisitCell(int cell, const Eigen::Vector3f& p, ClosestPoint& best) const {
  for (int i = cell_start_[cell]; i < cell_start_[cell + 1]; ++i) {
    const int k = cell_items_[i];
    const float* t = &corners_[9 * k];
    ClosestPoint c = ClosestPointOnTriangle(p, Eigen::Vector3f(t[0], t[1], t[2]),
                                            Eigen::Vector3f(t[3], t[4], t[5]),
                                            Eigen::Vector3f(t[6], t[7], t[8]));
    // Ties (a triangle listed in several cells, shared edges) go to the lower
    // index, so the answer does not depend on the visiting order. The first triangle
    // is taken even at an infinite or NaN distance, as in NearestTriangleBruteForce.
    if (best.triangle < 0 || c.squared_distance < best.squared_distance ||
        (c.squared_distance == best.squared_distance && triangle_ids_[k] < best.triangle)) {
      best = c;
      best.triangle = triangle_ids_[k];
    }
  }
}

ClosestPoint TriangleGrid::Nearest(const Eigen::Vector3f& p) const {
  ClosestPoint best;
  if (empty()) return best;
  best.squared_distance = std::numeric_limits<float>::infinity();
  int c0[3];
  for (int a = 0; a < 3; ++a) {
    const float f = std::floor((p[a] - origin_[a]) / cell_size_);
    c0[a] = static_cast<int>(std::clamp(f, 0.0f, static_cast<float>(dims_[a] - 1)));
  }
  const int max_r = std::max({dims_[0], dims_[1], dims_[2]});
  for (int r = 0; r <= max_r; ++r) {
    // The shell of cells at Chebyshev distance exactly r from c0.
    const int z_lo = std::max(c0[2] - r, 0), z_hi = std::min(c0[2] + r, dims_[2] - 1);
    const int y_lo = std::max(c0[1] - r, 0), y_hi = std::min(c0[1] + r, dims_[1] - 1);
    const int x_lo = std::max(c0[0] - r, 0), x_hi = std::min(c0[0] + r, dims_[0] - 1);
    for (int z = z_lo; z <= z_hi; ++z) {
      const bool z_face = std::abs(z - c0[2]) == r;
      for (int y = y_lo; y <= y_hi; ++y) {
        if (z_face || std::abs(y - c0[1]) == r) {
          for (int x = x_lo; x <= x_hi; ++x) VisitCell(CellIndex(x, y, z), p, best);
        } else {
          if (c0[0] - r >= 0) VisitCell(CellIndex(c0[0] - r, y, z), p, best);
          if (r > 0 && c0[0] + r < dims_[0]) VisitCell(CellIndex(c0[0] + r, y, z), p, best);
        }
      }
    }
    // Every unsearched cell lies beyond one of the faces of the searched box
    // (where the grid extends past it); stop once all of them are farther away
    // than the best triangle so far.
    float bound = std::numeric_limits<float>::infinity();
    for (int a = 0; a < 3; ++a) {
      if (c0[a] - r > 0) {
        bound = std::min(bound, std::max(0.0f, p[a] - (origin_[a] + (c0[a] - r) * cell_size_)));
      }
      if (c0[a] + r < dims_[a] - 1) {
        bound = std::min(bound, std::max(0.0f, origin_[a] + (c0[a] + r + 1) * cell_size_ - p[a]));
      }
    }
    if (bound == std::numeric_limits<float>::infinity()) break;  // whole grid searched
    if (best.squared_distance <= bound * bound) break;
  }
  return best;
}

}  // namespace rigless
