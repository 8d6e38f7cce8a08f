// Proxy meshes: a decimated stand-in for a mesh larger than the network's face
// budget, and the map that carries per-vertex results (skinning weights) from
// the proxy back to every vertex of the original mesh (docs/network.md: the
// network runs on the proxy, LBS on the full mesh). docs/proxy.md has the
// design and the measured times.
//
// Decimation runs separately on each connected component, with a face budget
// proportional to the component's face count and a floor per component, so
// that no component vanishes (an eye or a button keeps at least a few faces).
// It has two stages, both edge collapses onto an existing vertex:
//   1. a component with more than three times its budget of faces is first
//      brought down to that by meshoptimizer's meshopt_simplify (quadric
//      error, no collapse that flips a face; passes over what is left, each
//      removing a share of it, so about linear in the faces). It checks no
//      link condition, so faces it folds onto the same three vertices are
//      removed from its result;
//   2. OpenMesh's quadric decimater (with its normal-flipping guard) takes it
//      from there to the budget. The shipped model was trained on proxies of
//      this decimater, and its last steps decide what the network sees
//      (docs/proxy.md: meshopt_simplify alone to the budget raised the
//      evaluation's edge error by 2.7 %). It runs on at most three times the
//      budget, so its cost does not grow with the mesh.
//
// Faces that repeat a vertex index are left out first. Faces OpenMesh's
// halfedge mesh cannot hold (a third face on an edge, a face that would join
// two fans at a vertex whose one-ring is already closed) are left out when a
// component enters stage 2. The vertices of faces left out are still mapped.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "core/base/matrix.h"
#include "core/geometry/mesh.h"

namespace rigless {

struct ProxyOptions {
  // Face budget of the proxy (≥ 1). A mesh with at most this many faces is its
  // own proxy. Otherwise the proxy has about this many faces: it can exceed it
  // when the per-component floors below add up to more, or when the decimaters
  // run out of legal collapses; it is a few under it when faces are left out.
  // Default 5000, the size the paper's network was trained on (docs/network.md).
  int max_faces = 5000;
  // Each connected component keeps at least min(its faces, this) faces (≥ 1;
  // fewer only where faces are left out).
  // Default 8: a closed component cannot go below 4 (a tetrahedron) anyway;
  // 8 keeps small parts recognisable.
  int min_faces_per_component = 8;
  // OpenMesh's decimater (stage 2) refuses collapses that turn a face normal by
  // more than this many degrees (0, 180]. Default 60: prevents fold-overs that
  // would make the proxy's normals (a network input) meaningless. (Stage 1's
  // fixed rule is 90°: meshopt_simplify refuses collapses that flip a face.)
  float max_normal_deviation_degrees = 60;
};

struct Proxy {
  // The decimated mesh (or a copy of the input when it is within budget). Its
  // vertices are a subset of the input's vertices (both stages collapse an
  // edge onto one of its end vertices, so survivors stay where they were),
  // each used by a face, numbered independently of the input: component by
  // component, in order of first use by the input's faces.
  Mesh mesh;
  // True when `mesh` is the input itself: then proxy vertex i is original
  // vertex i and ProxyToOriginal returns its input unchanged.
  bool identity = false;
  // Per PROXY vertex: the original vertex it sits on (proxy vertices are a
  // subset of the original positions). Lets per-frame work pose the proxy by
  // gathering rows of a full-resolution frame instead of re-decimating it.
  std::vector<int32_t> source_vertex;
  // Per ORIGINAL vertex: the proxy triangle (row of mesh.faces) it maps to.
  // A vertex the proxy kept maps to a triangle of which it is a corner. Any
  // other vertex of a face that does not repeat a vertex maps to the nearest
  // proxy triangle of its own connected component (so near-touching parts,
  // e.g. fingers, do not borrow each other's values); a vertex no such face
  // uses (isolated, or only on faces that repeat a vertex) maps to the nearest
  // proxy triangle overall.
  std::vector<int32_t> triangle;
  // Per ORIGINAL vertex (N_original×3): barycentric weights of the closest point
  // on `triangle`, in the corner order of mesh.faces; each ≥ 0, rows sum to 1.
  RowMatrix<float, 3> barycentric;
  // Faces left out (see file comment): input faces that repeat a vertex, plus
  // faces OpenMesh's halfedge mesh refused (for a component coarsened by stage
  // 1, faces of its coarse version). 0 when identity.
  int refused_faces = 0;
  // Connected components of the input faces that do not repeat a vertex (of
  // all faces when identity); each has ≥ 1 proxy face.
  int num_components = 0;
};

// Builds the proxy of `mesh`.
//
// Success: see Proxy. Deterministic for a given mesh and options (no random
// sampling, no threads): training and serving build the same proxy.
// Preconditions: finite coordinates (core/geometry/validate.h checks them).
// Errors:
//   INVALID_ARGUMENT  an option is out of range (message names the field); a
//                     face index is outside [0, num_vertices) (names the face);
//                     the mesh has no faces, or over budget, only faces that
//                     repeat a vertex.
// Cost: for a mesh within budget, a copy and one pass over the faces. Otherwise
// about linear in the mesh size: stage 1's passes over each component (each
// removes a share of what is left), stage 2 on at most three times the budget
// (bounded by the budget, not the mesh), and a grid query per collapsed vertex.
// docs/proxy.md has timings (one core: 100k vertices ~0.3 s, 1M ~4 s).
// Thread safety: no shared state; concurrent calls are fine.
absl::StatusOr<Proxy> BuildProxy(const Mesh& mesh, const ProxyOptions& options = {});

// Interpolates per-proxy-vertex values to every original vertex:
// row i = Σ_k barycentric(i, k) · proxy_values(mesh.faces(triangle[i], k), :).
// `proxy_values` is N_proxy×C (e.g. skinning weights, N_proxy×K); the result is
// N_original×C. Rows on the simplex stay on the simplex (convex combination).
// Row-major in and out, so each output row is three contiguous rows blended
// and written once (a column-major result cost a transposing copy into
// DenseWeights: seconds for a million vertices).
// Precondition: proxy_values.rows() == proxy.mesh.num_vertices() (checked;
// the process aborts with a message otherwise, as for an out-of-range index).
RowMatrixXf ProxyToOriginal(const Proxy& proxy, const Eigen::Ref<const RowMatrixXf>& proxy_values);

}  // namespace rigless
