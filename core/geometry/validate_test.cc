#include "core/geometry/validate.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <limits>
#include <string>

#include "absl/strings/str_cat.h"

namespace rigless {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

// A unit square split into two triangles, plus a vertex for degenerate faces.
Mesh Square() {
  Mesh mesh;
  mesh.vertices.resize(5, 3);
  mesh.vertices << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0.5f, 0, 0;
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2, 0, 2, 3;
  return mesh;
}

TEST(ValidateMeshTest, AcceptsCleanMeshUnchanged) {
  Mesh mesh = Square();
  const Mesh before = mesh;
  absl::StatusOr<ValidationReport> report = ValidateMesh("target rest mesh", mesh, {});
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->degenerate_faces_dropped, 0);
  EXPECT_EQ(report->zero_area_faces_dropped, 0);
  EXPECT_EQ(mesh.faces, before.faces);
  EXPECT_EQ(mesh.vertices, before.vertices);
}

TEST(ValidateMeshTest, EmptyMeshIsRejected) {
  Mesh no_faces = Square();
  no_faces.faces.resize(0, 3);
  absl::StatusOr<ValidationReport> report = ValidateMesh("source rest mesh", no_faces, {});
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(report.status().message()),
              StartsWith("source rest mesh: mesh is empty"));

  Mesh no_vertices;
  no_vertices.faces.resize(1, 3);
  no_vertices.faces << 0, 1, 2;
  report = ValidateMesh("source rest mesh", no_vertices, {});
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(report.status().message()), HasSubstr("0 vertices"));
}

TEST(ValidateMeshTest, NanCoordinateNamesVertexAndAxis) {
  Mesh mesh = Square();
  mesh.vertices(3, 1) = std::numeric_limits<float>::quiet_NaN();
  absl::StatusOr<ValidationReport> report = ValidateMesh("target rest mesh", mesh, {});
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(report.status().message(), "target rest mesh: vertex 3 has a NaN y coordinate");
}

TEST(ValidateMeshTest, InfiniteCoordinateNamesVertexAxisAndSign) {
  Mesh mesh = Square();
  mesh.vertices(4, 2) = -std::numeric_limits<float>::infinity();
  absl::StatusOr<ValidationReport> report = ValidateMesh("upload", mesh, {});
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(report.status().message(), "upload: vertex 4 has a -inf z coordinate");
}

// Found by fuzz/draco_fuzzer: a triangle at 7e31 made every squared distance infinite, and
// BuildProxy's nearest-triangle search mapped vertices to no triangle.
TEST(ValidateMeshTest, CoordinateBeyondTheLimitNamesVertexAxisValueAndLimit) {
  Mesh mesh = Square();
  mesh.vertices(1, 0) = 7.25e31f;
  absl::StatusOr<ValidationReport> report = ValidateMesh("upload", mesh, {});
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(report.status().message(),
            "upload: vertex 1 has x coordinate 7.25e+31, beyond the limit of ±1e+08 "
            "(max_abs_coordinate)");
  mesh.vertices(1, 0) = -1e8f;  // the limit itself is accepted
  EXPECT_TRUE(ValidateMesh("upload", mesh, {}).ok());
  EXPECT_FALSE(ValidateMesh("upload", mesh, {.max_abs_coordinate = 1e7f}).ok());
}

// Frames get the rest meshes' bound: a 1e31 coordinate in a frame used to be transferred.
TEST(ValidateFrameTest, HoldsFramesToTheMeshCoordinateBound) {
  Vertices frame = Square().vertices;
  EXPECT_TRUE(ValidateFrame("frame 3", frame).ok());
  frame(2, 1) = 1e31f;
  absl::Status s = ValidateFrame("frame 3", frame);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(),
            "frame 3: vertex 2 has y coordinate 1e+31, beyond the limit of ±1e+08 "
            "(max_abs_coordinate)");
  frame(2, 1) = -1e8f;  // the limit itself is accepted
  EXPECT_TRUE(ValidateFrame("frame 3", frame).ok());
  frame(0, 2) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(ValidateFrame("frame 3", frame).message(), "frame 3: vertex 0 has a NaN z coordinate");
  EXPECT_FALSE(ValidateFrame("frame 3", Square().vertices, {.max_abs_coordinate = 0.5f}).ok());
}

TEST(ValidateMeshTest, FaceIndexOutOfRangeNamesFaceCornerValueAndCount) {
  for (int bad : {5, -1}) {
    Mesh mesh = Square();
    mesh.faces(1, 2) = bad;
    absl::StatusOr<ValidationReport> report = ValidateMesh("target rest mesh", mesh, {});
    EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(report.status().message()),
                StartsWith(absl::StrCat("target rest mesh: face 1 corner 2 refers to vertex ", bad,
                                        ", but the mesh has 5 vertices")));
  }
}

TEST(ValidateMeshTest, CountsOverLimitsAreInvalidArgumentWithCountAndLimit) {
  Mesh mesh = Square();
  absl::StatusOr<ValidationReport> report =
      ValidateMesh("target rest mesh", mesh, MeshLimits{.max_vertices = 4});
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(report.status().message()),
              StartsWith("target rest mesh: 5 vertices exceed the limit of 4"));

  report = ValidateMesh("target rest mesh", mesh, MeshLimits{.max_faces = 1});
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(report.status().message()),
              StartsWith("target rest mesh: 2 faces exceed the limit of 1"));

  // Exactly at the limits is fine.
  report = ValidateMesh("target rest mesh", mesh, MeshLimits{.max_vertices = 5, .max_faces = 2});
  EXPECT_TRUE(report.ok()) << report.status();
}

TEST(ValidateMeshTest, DropsRepeatedIndexAndZeroAreaFacesKeepingOrder) {
  Mesh mesh = Square();
  mesh.faces.resize(6, 3);
  mesh.faces << 0, 1, 2,  // kept
      1, 1, 3,            // repeated index
      0, 4, 1,            // collinear: vertex 4 is on edge 0-1
      0, 2, 3,            // kept
      2, 3, 2,            // repeated index
      3, 1, 0;            // kept
  const Vertices vertices_before = mesh.vertices;
  absl::StatusOr<ValidationReport> report = ValidateMesh("target rest mesh", mesh, {});
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_EQ(report->degenerate_faces_dropped, 2);
  EXPECT_EQ(report->zero_area_faces_dropped, 1);
  Faces expected(3, 3);
  expected << 0, 1, 2, 0, 2, 3, 3, 1, 0;
  EXPECT_EQ(mesh.faces, expected);
  EXPECT_EQ(mesh.vertices, vertices_before);
}

TEST(ValidateMeshTest, ZeroAreaToleranceIsRelativeToMeshSize) {
  // The same shapes at millimetre and kilometre scale: a thin sliver and a
  // small triangle (sides 1e-5 of the mesh) are kept; an exactly collinear
  // triangle and one with sides at float resolution (1e-7) are dropped.
  for (float scale : {1e-3f, 1e3f}) {
    SCOPED_TRACE(scale);
    Mesh mesh;
    mesh.vertices.resize(11, 3);
    mesh.vertices << 0, 0, 0, 1, 0, 0, 0.5f, 1e-4f, 0, 0.25f, 0, 0,   // 0-3
        0.3f, 0.3f, 0, 0.3f + 1e-5f, 0.3f, 0, 0.3f, 0.3f + 1e-5f, 0,  // 4-6
        0.3f + 1e-7f, 0.3f, 0, 0.3f, 0.3f + 1e-7f, 0,                 // 7-8
        0, 1, 0, 1, 1, 0;                                             // 9-10
    mesh.vertices *= scale;
    mesh.faces.resize(5, 3);
    mesh.faces << 0, 1, 2,  // sliver, kept
        0, 3, 1,            // collinear, dropped
        4, 5, 6,            // small, kept
        4, 7, 8,            // at float resolution, dropped
        1, 10, 9;           // kept
    absl::StatusOr<ValidationReport> report = ValidateMesh("mesh", mesh, {});
    ASSERT_TRUE(report.ok()) << report.status();
    EXPECT_EQ(report->zero_area_faces_dropped, 2);
    Faces expected(3, 3);
    expected << 0, 1, 2, 4, 5, 6, 1, 10, 9;
    EXPECT_EQ(mesh.faces, expected);
  }
}

TEST(ValidateMeshTest, AllFacesDegenerateIsAnErrorAndLeavesMeshUnchanged) {
  Mesh mesh = Square();
  mesh.faces << 0, 0, 1, 0, 4, 1;
  const Faces before = mesh.faces;
  absl::StatusOr<ValidationReport> report = ValidateMesh("target rest mesh", mesh, {});
  EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(report.status().message(),
            "target rest mesh: all 2 faces are degenerate (1 repeat a vertex, 1 have zero area); "
            "nothing is left to use");
  EXPECT_EQ(mesh.faces, before);
}

TEST(ValidateMeshTest, AllVerticesAtOnePointIsAnError) {
  Mesh mesh = Square();
  mesh.vertices.setConstant(2.5f);
  EXPECT_EQ(ValidateMesh("m", mesh, {}).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace rigless
