#include "core/retarget/attached_pieces.h"

#include <algorithm>
#include <numeric>
#include <vector>

#include "core/geometry/triangle_grid.h"

namespace rigless {
namespace {

int Find(std::vector<int>& parent, int x) {
  while (parent[x] != x) x = parent[x] = parent[parent[x]];
  return x;
}

}  // namespace

int AttachLoosePieces(const Mesh& mesh, DenseWeights* weights,
                      const AttachedPiecesOptions& options) {
  const int n = mesh.num_vertices();
  if (n == 0 || mesh.num_faces() == 0) return 0;
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int c = 1; c < 3; ++c) {
      const int a = Find(parent, mesh.faces(f, 0)), b = Find(parent, mesh.faces(f, c));
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  }
  std::vector<int> component(n), count(n, 0);
  std::vector<Eigen::Vector3f> low(n, Eigen::Vector3f::Constant(1e30f)),
      high(n, Eigen::Vector3f::Constant(-1e30f));
  for (int v = 0; v < n; ++v) {
    const int c = component[v] = Find(parent, v);
    ++count[c];
    low[c] = low[c].cwiseMin(mesh.vertices.row(v).transpose());
    high[c] = high[c].cwiseMax(mesh.vertices.row(v).transpose());
  }
  const float height = mesh.vertices.col(1).maxCoeff() - mesh.vertices.col(1).minCoeff();
  std::vector<char> piece(n, 0);
  bool any_piece = false, any_body = false;
  for (int c = 0; c < n; ++c) {
    if (count[c] == 0) continue;
    const bool small = count[c] < options.max_piece_vertex_fraction * n &&
                       (high[c] - low[c]).norm() < options.max_piece_size * height;
    piece[c] = small;
    any_piece |= small;
    any_body |= !small;
  }
  if (!any_piece || !any_body) return 0;
  std::vector<int32_t> body_faces;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    if (!piece[component[mesh.faces(f, 0)]]) body_faces.push_back(f);
  }
  const TriangleGrid grid(mesh.vertices, mesh.faces, body_faces);
  DenseWeights& w = *weights;
  int changed = 0;
  // Read body rows only: they never change here, so the order of the loop does not matter.
  for (int v = 0; v < n; ++v) {
    if (!piece[component[v]]) continue;
    const ClosestPoint hit = grid.Nearest(mesh.vertices.row(v).transpose());
    if (hit.triangle < 0) continue;
    Eigen::RowVectorXf row = Eigen::RowVectorXf::Zero(w.cols());
    for (int c = 0; c < 3; ++c) row += hit.barycentric[c] * w.row(mesh.faces(hit.triangle, c));
    w.row(v) = row;
    ++changed;
  }
  return changed;
}

}  // namespace rigless
