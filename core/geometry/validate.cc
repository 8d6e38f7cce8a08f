#include "core/geometry/validate.h"

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace rigless {
namespace {

constexpr const char* kAxisNames[3] = {"x", "y", "z"};

// The coordinate check rest meshes and frames share: finite and within ±max_abs_coordinate.
// `name` starts the message, which names the vertex, the axis and the value.
absl::Status CheckCoordinates(const std::string& name, const Vertices& vertices,
                              const MeshLimits& limits) {
  for (Eigen::Index v = 0; v < vertices.rows(); ++v) {
    for (int axis = 0; axis < 3; ++axis) {
      const float value = vertices(v, axis);
      if (std::isfinite(value)) {
        if (std::abs(value) <= limits.max_abs_coordinate) continue;
        return absl::InvalidArgumentError(absl::StrCat(
            name, ": vertex ", v, " has ", kAxisNames[axis], " coordinate ", value,
            ", beyond the limit of ±", limits.max_abs_coordinate, " (max_abs_coordinate)"));
      }
      const char* what = std::isnan(value) ? "a NaN" : (value > 0 ? "a +inf" : "a -inf");
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": vertex ", v, " has ", what, " ", kAxisNames[axis], " coordinate"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateFrame(std::string_view frame_name, const Vertices& positions,
                           const MeshLimits& limits) {
  return CheckCoordinates(std::string(frame_name), positions, limits);
}

absl::StatusOr<ValidationReport> ValidateMesh(std::string_view mesh_name, Mesh& mesh,
                                              const MeshLimits& limits) {
  // absl::StrCat here does not take std::string_view (Debian's abseil is built
  // with its own string_view type).
  const std::string name(mesh_name);
  const Eigen::Index num_vertices = mesh.vertices.rows();
  const Eigen::Index num_faces = mesh.faces.rows();

  if (num_vertices == 0 || num_faces == 0) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": mesh is empty (", num_vertices,
                                                   " vertices, ", num_faces,
                                                   " faces); a mesh needs at least one triangle"));
  }
  if (num_vertices > limits.max_vertices) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": ", num_vertices,
                                                   " vertices exceed the limit of ",
                                                   limits.max_vertices, " (max_vertices)"));
  }
  if (num_faces > limits.max_faces) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, ": ", num_faces, " faces exceed the limit of ", limits.max_faces, " (max_faces)"));
  }

  if (absl::Status s = CheckCoordinates(name, mesh.vertices, limits); !s.ok()) return s;

  for (Eigen::Index f = 0; f < num_faces; ++f) {
    for (int corner = 0; corner < 3; ++corner) {
      const int32_t index = mesh.faces(f, corner);
      if (index < 0 || index >= num_vertices) {
        return absl::InvalidArgumentError(absl::StrCat(
            name, ": face ", f, " corner ", corner, " refers to vertex ", index,
            ", but the mesh has ", num_vertices, " vertices (valid: 0..", num_vertices - 1, ")"));
      }
    }
  }

  // Areas in double: products of floats are exact there, so a triangle that is
  // collinear in float comes out (near) zero rather than as rounding noise.
  const Eigen::Vector3d lo = mesh.vertices.colwise().minCoeff().cast<double>();
  const Eigen::Vector3d hi = mesh.vertices.colwise().maxCoeff().cast<double>();
  const double diagonal_sq = (hi - lo).squaredNorm();
  // |cross| is twice the area; compare squared values to avoid a sqrt per face.
  const double min_twice_area = 2.0 * kZeroAreaRelativeTolerance * diagonal_sq;
  const double min_twice_area_sq = min_twice_area * min_twice_area;

  // Compacts in place: a row is only written once an earlier face was kept, so
  // if every face is dropped (the error case) the mesh is still untouched.
  ValidationReport report;
  Eigen::Index num_kept = 0;
  for (Eigen::Index f = 0; f < num_faces; ++f) {
    const int32_t a = mesh.faces(f, 0), b = mesh.faces(f, 1), c = mesh.faces(f, 2);
    if (a == b || b == c || a == c) {
      ++report.degenerate_faces_dropped;
      continue;
    }
    const Eigen::Vector3d pa = mesh.vertices.row(a).cast<double>();
    const Eigen::Vector3d pb = mesh.vertices.row(b).cast<double>();
    const Eigen::Vector3d pc = mesh.vertices.row(c).cast<double>();
    // `<=` so that a mesh whose vertices all coincide (diagonal 0) drops all.
    if ((pb - pa).cross(pc - pa).squaredNorm() <= min_twice_area_sq) {
      ++report.zero_area_faces_dropped;
      continue;
    }
    if (num_kept != f) mesh.faces.row(num_kept) = mesh.faces.row(f);
    ++num_kept;
  }

  if (num_kept == 0) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": all ", num_faces, " faces are degenerate (",
                     report.degenerate_faces_dropped, " repeat a vertex, ",
                     report.zero_area_faces_dropped, " have zero area); nothing is left to use"));
  }
  if (num_kept < num_faces) mesh.faces.conservativeResize(num_kept, 3);
  return report;
}

}  // namespace rigless
