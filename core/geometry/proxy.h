// Proxy meshes: a decimated stand-in for a mesh larger than the network's face
// budget, and the map that carries per-vertex results (skinning weights) from
// the proxy back to every vertex of the original mesh (docs/MODEL.md: the
// network runs on the proxy, LBS on the full mesh). docs/proxy.md has the
// design and the measured times.
//
// Decimation is OpenMesh's quadric decimater (with its normal-flipping guard),
// run separately on each connected component with a face budget proportional
// to the component's face count and a floor per component, so that no
// component vanishes (an eye or a button keeps at least a few faces).
//
// Faces OpenMesh's halfedge mesh cannot hold (a third face on an edge, a face
// that would join two fans at a vertex whose one-ring is already closed,
// degenerate faces that repeat a vertex) are left out of the proxy; their
// vertices are still mapped.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "core/geometry/mesh.h"

namespace rigless {

struct ProxyOptions {
  // Face budget of the proxy (≥ 1). A mesh with at most this many faces is its
  // own proxy. Otherwise the proxy has about this many faces: it can exceed it
  // when the per-component floors below add up to more, or when the decimater
  // runs out of legal collapses. Default 5000, the size the paper's network
  // was trained on (docs/MODEL.md).
  int max_faces = 5000;
  // Each connected component keeps at least min(its faces, this) faces (≥ 1).
  // Default 8: a closed component cannot go below 4 (a tetrahedron) anyway;
  // 8 keeps small parts recognisable.
  int min_faces_per_component = 8;
  // The decimater refuses collapses that turn a face normal by more than this
  // many degrees (0, 180]. Default 60: prevents fold-overs that would make the
  // proxy's normals (a network input) meaningless.
  float max_normal_deviation_degrees = 60;
};

struct Proxy {
  // The decimated mesh (or a copy of the input when it is within budget). Its
  // vertices are a subset of the input's positions (quadric placement keeps
  // surviving vertices where they were), numbered independently of the input.
  Mesh mesh;
  // True when `mesh` is the input itself: then proxy vertex i is original
  // vertex i and TransferToOriginal returns its input unchanged.
  bool identity = false;
  // Per PROXY vertex: the original vertex it sits on (proxy vertices are a
  // subset of the original positions). Lets per-frame work pose the proxy by
  // gathering rows of a full-resolution frame instead of re-decimating it.
  std::vector<int32_t> source_vertex;
  // Per ORIGINAL vertex: the proxy triangle (row of mesh.faces) it maps to.
  // A vertex on a face kept in the proxy maps to the nearest proxy triangle of
  // its own connected component (so near-touching parts, e.g. fingers, do not
  // borrow each other's values); a vertex that no proxy-building face uses
  // (isolated, or only on refused faces) maps to the nearest proxy triangle
  // overall. A vertex the proxy kept maps to a triangle of which it is a corner.
  std::vector<int32_t> triangle;
  // Per ORIGINAL vertex (N_original×3): barycentric weights of the closest point
  // on `triangle`, in the corner order of mesh.faces; each ≥ 0, rows sum to 1.
  Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor> barycentric;
  // Input faces left out because OpenMesh refused them (see file comment).
  int refused_faces = 0;
  // Connected components of the faces OpenMesh accepted; each has ≥ 1 proxy face.
  int num_components = 0;
};

// Builds the proxy of `mesh`.
//
// Success: see Proxy. Deterministic for a given mesh and options.
// Preconditions: finite coordinates (core/io/validate.h checks them).
// Errors:
//   INVALID_ARGUMENT  an option is out of range (message names the field); a
//                     face index is outside [0, num_vertices) (names the face);
//                     the mesh has no faces, or over budget, none that
//                     OpenMesh accepts.
// Cost: for a mesh within budget, a copy and one pass over the faces. Otherwise
// O(N log N) decimation plus a grid query per original vertex; docs/proxy.md
// has timings (a 200k-vertex, 400k-face mesh to 5000 faces: about 7 s of one
// core, almost all of it in OpenMesh's decimater).
// Thread safety: no shared state; concurrent calls are fine.
absl::StatusOr<Proxy> BuildProxy(const Mesh& mesh, const ProxyOptions& options = {});

// Interpolates per-proxy-vertex values to every original vertex:
// row i = Σ_k barycentric(i, k) · proxy_values(mesh.faces(triangle[i], k), :).
// `proxy_values` is N_proxy×C (e.g. skinning weights, N_proxy×K); the result is
// N_original×C. Rows on the simplex stay on the simplex (convex combination).
// Precondition: proxy_values.rows() == proxy.mesh.num_vertices() (checked;
// the process aborts with a message otherwise, as for an out-of-range index).
Eigen::MatrixXf TransferToOriginal(const Proxy& proxy,
                                   const Eigen::Ref<const Eigen::MatrixXf>& proxy_values);

}  // namespace rigless
