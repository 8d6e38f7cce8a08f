// The server's upload path on untrusted bytes: UploadMesh's Draco bytes go through
// DecodeDraco, the server's size limits, then Retargeter::PrepareMesh's first steps
// (ValidateMesh, ComputeNormalization, BuildProxy). See server/server.cc (the mesh
// cache's builder) and core/retarget/retargeter.cc.
//
// Invariants checked beyond "no crash":
//   * a decoded mesh has 3 columns per face and at least one vertex;
//   * ValidateMesh success => at least one face, every coordinate finite, every index in
//     [0, N), no face with a repeated corner, and the vertices untouched; failure => the
//     mesh is unchanged;
//   * a validated mesh re-encodes with EncodeDraco (kSequential) to bytes that decode to
//     the same vertex count and faces (the order-preserving round trip draco_codec.h
//     promises) whenever the encoder accepts it;
//   * BuildProxy success (run on meshes of at most 1,000 faces) => proxy indices in range,
//     one triangle and barycentric row per original vertex, barycentric weights >= 0
//     summing to 1.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string_view>

#include "core/codec/draco_codec.h"
#include "core/geometry/validate.h"
#include "core/preprocess/normalize.h"
#include "core/preprocess/proxy.h"
#include "fuzz/fuzz_util.h"

namespace {

using rigless::Mesh;

void CheckIndices(const Mesh& mesh, const char* what) {
  const int n = mesh.num_vertices();
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) {
      const int v = mesh.faces(f, c);
      FUZZ_CHECK(v >= 0 && v < n, "%s: face %d corner %d is %d, outside [0, %d)", what, f, c, v, n);
    }
  }
}

void CheckProxy(const Mesh& mesh) {
  // The decimater is the slow part; the server runs it on every upload, the fuzzer on
  // small meshes only: under ASan + UBSan a seed of 2,988 faces (mrfixit) took 5-10 s per
  // input on a loaded machine, one of 576 faces (Fox) under a second, so the bound keeps
  // every input well below scripts/fuzz's -timeout (30 s for this target).
  constexpr int kMaxProxyFaces = 1000;
  if (mesh.num_faces() > kMaxProxyFaces) return;
  absl::StatusOr<rigless::Proxy> proxy =
      rigless::BuildProxy(mesh, rigless::ProxyOptions{.max_faces = 200});
  if (!proxy.ok()) return;
  CheckIndices(proxy->mesh, "proxy");
  const int n = mesh.num_vertices();
  FUZZ_CHECK(static_cast<int>(proxy->triangle.size()) == n,
             "proxy has %zu triangles for %d vertices", proxy->triangle.size(), n);
  FUZZ_CHECK(proxy->barycentric.rows() == n, "proxy has %td barycentric rows for %d vertices",
             static_cast<ptrdiff_t>(proxy->barycentric.rows()), n);
  FUZZ_CHECK(static_cast<int>(proxy->source_vertex.size()) == proxy->mesh.num_vertices(),
             "proxy source_vertex has %zu entries for %d proxy vertices",
             proxy->source_vertex.size(), proxy->mesh.num_vertices());
  for (int32_t s : proxy->source_vertex) {
    FUZZ_CHECK(s >= 0 && s < n, "proxy source vertex %d outside [0, %d)", s, n);
  }
  for (int i = 0; i < n; ++i) {
    const int t = proxy->triangle[i];
    FUZZ_CHECK(t >= 0 && t < proxy->mesh.num_faces(), "vertex %d maps to proxy triangle %d of %d",
               i, t, proxy->mesh.num_faces());
    const float sum = proxy->barycentric.row(i).sum();
    FUZZ_CHECK(proxy->barycentric.row(i).minCoeff() >= 0 && std::abs(sum - 1) < 1e-3f,
               "vertex %d has barycentric weights (%g, %g, %g)", i, proxy->barycentric(i, 0),
               proxy->barycentric(i, 1), proxy->barycentric(i, 2));
  }
}

// Bit-identical, so that a NaN coordinate (which ValidateMesh rejects) equals itself.
bool SameVertices(const rigless::Vertices& a, const rigless::Vertices& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::memcmp(a.data(), b.data(), sizeof(float) * a.size()) == 0;
}

void CheckRoundTrip(const Mesh& mesh) {
  absl::StatusOr<std::string> bytes = rigless::EncodeDraco(mesh);
  if (!bytes.ok()) return;  // e.g. more vertices than 3 x faces, a limit of Draco's
  absl::StatusOr<Mesh> again = rigless::DecodeDraco(*bytes);
  FUZZ_CHECK(again.ok(), "EncodeDraco's bytes do not decode: %s",
             std::string(again.status().message()).c_str());
  FUZZ_CHECK(again->num_vertices() == mesh.num_vertices() && again->faces == mesh.faces,
             "round trip changed the mesh: %d/%d vertices, %d/%d faces", again->num_vertices(),
             mesh.num_vertices(), again->num_faces(), mesh.num_faces());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<Mesh> decoded = rigless::DecodeDraco(bytes);
  if (!decoded.ok()) return 0;
  Mesh& mesh = *decoded;
  FUZZ_CHECK(mesh.num_vertices() > 0, "decoded a mesh without vertices");
  FUZZ_CHECK(mesh.faces.cols() == 3 && mesh.vertices.cols() == 3, "decoded mesh is not N x 3");

  // The server's own limits (ServerOptions::mesh_limits defaults) before preparation.
  const rigless::MeshLimits limits;
  if (mesh.num_vertices() > limits.max_vertices || mesh.num_faces() > limits.max_faces) return 0;

  const Mesh before = mesh;
  absl::StatusOr<rigless::ValidationReport> report = rigless::ValidateMesh("upload", mesh, limits);
  if (!report.ok()) {
    FUZZ_CHECK(SameVertices(mesh.vertices, before.vertices) && mesh.faces == before.faces,
               "ValidateMesh failed but changed the mesh");
    return 0;
  }
  FUZZ_CHECK(mesh.num_faces() > 0, "validated mesh has no faces");
  FUZZ_CHECK(SameVertices(mesh.vertices, before.vertices), "ValidateMesh changed the vertices");
  FUZZ_CHECK(
      mesh.num_faces() + report->degenerate_faces_dropped + report->zero_area_faces_dropped ==
          before.num_faces(),
      "ValidateMesh's report does not add up");
  FUZZ_CHECK(mesh.vertices.allFinite(), "validated mesh has a non-finite coordinate");
  CheckIndices(mesh, "validated mesh");
  for (int f = 0; f < mesh.num_faces(); ++f) {
    const auto face = mesh.faces.row(f);
    FUZZ_CHECK(face(0) != face(1) && face(1) != face(2) && face(0) != face(2),
               "validated face %d has a repeated corner", f);
  }

  if (!rigless::ComputeNormalization(mesh.vertices).ok()) return 0;
  CheckRoundTrip(mesh);
  CheckProxy(mesh);
  return 0;
}
