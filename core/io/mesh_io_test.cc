#include "core/io/mesh_io.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "tests/testing/shared_assets.h"

namespace rigless {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

fs::path TempPath(const std::string& name) {
  const fs::path dir = fs::path(::testing::TempDir()) / "rigless_mesh_io_test";
  fs::create_directories(dir);
  return dir / name;
}

void WriteText(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
}

Mesh MakeMesh(std::vector<float> coords, std::vector<int32_t> indices) {
  Mesh mesh;
  mesh.vertices = Eigen::Map<Vertices>(coords.data(), coords.size() / 3, 3);
  mesh.faces = Eigen::Map<Faces>(indices.data(), indices.size() / 3, 3);
  return mesh;
}

// Three triangles sharing the edge 0-1: a non-manifold edge that a halfedge
// mesh cannot hold.
Mesh ThreeTrianglesOnOneEdge() {
  return MakeMesh({0, 0, 0, 1, 0, 0, 0.5f, 1, 0, 0.5f, -1, 0, 0.5f, 0, 1},
                  {0, 1, 2, 1, 0, 3, 0, 1, 4});
}

// Two closed cones whose apexes are the same vertex 0: a non-manifold vertex.
// Vertices are numbered in order of first use by the faces, so that STL (which
// numbers vertices by first appearance) reproduces the order too.
Mesh TwoConesTouchingAtApex() {
  constexpr int kRing = 5;
  std::vector<float> coords = {0, 0, 0};
  std::vector<int32_t> indices;
  for (float side : {1.0f, -1.0f}) {
    const int first = static_cast<int>(coords.size() / 3);
    for (int i = 0; i < kRing; ++i) {
      const float angle = 2.0f * std::numbers::pi_v<float> * i / kRing;
      coords.insert(coords.end(), {std::cos(angle), side, std::sin(angle)});
    }
    const int center = first + kRing;
    coords.insert(coords.end(), {0, side, 0});
    for (int i = 0; i < kRing; ++i) {
      const int a = first + i, b = first + (i + 1) % kRing;
      indices.insert(indices.end(), {0, a, b});
    }
    for (int i = 0; i < kRing; ++i) {
      const int a = first + i, b = first + (i + 1) % kRing;
      indices.insert(indices.end(), {center, b, a});
    }
  }
  return MakeMesh(coords, indices);
}

// Two disjoint tetrahedra with non-round coordinates (tests exact float I/O).
Mesh TwoTetrahedra() {
  std::vector<float> coords;
  std::vector<int32_t> indices;
  for (float offset : {0.0f, 10.0f}) {
    const int b = static_cast<int>(coords.size() / 3);
    coords.insert(coords.end(), {offset + 0.1f, 0.2f, 0.3f, offset + 1.0f / 3.0f, 0, 0, offset,
                                 1e-7f, 0, offset, 0, 123456.789f});
    indices.insert(indices.end(),
                   {b, b + 1, b + 2, b, b + 3, b + 1, b + 1, b + 3, b + 2, b, b + 2, b + 3});
  }
  return MakeMesh(coords, indices);
}

void ExpectSameMesh(const Mesh& actual, const Mesh& expected) {
  ASSERT_EQ(actual.num_vertices(), expected.num_vertices());
  ASSERT_EQ(actual.num_faces(), expected.num_faces());
  EXPECT_EQ(actual.vertices, expected.vertices);  // bit-identical, same order
  EXPECT_EQ(actual.faces, expected.faces);
}

class RoundTripTest : public ::testing::TestWithParam<std::string> {};

TEST_P(RoundTripTest, KeepsVerticesFacesAndOrder) {
  const std::string ext = GetParam();
  const std::vector<std::pair<std::string, Mesh>> meshes = {{"edge3", ThreeTrianglesOnOneEdge()},
                                                            {"cones", TwoConesTouchingAtApex()},
                                                            {"tets", TwoTetrahedra()}};
  for (const auto& [name, mesh] : meshes) {
    SCOPED_TRACE(name + "." + ext);
    const fs::path path = TempPath("roundtrip_" + name + "." + ext);
    ASSERT_TRUE(WriteMesh(path, mesh).ok());
    absl::StatusOr<Mesh> read = ReadMesh(path);
    ASSERT_TRUE(read.ok()) << read.status();
    ExpectSameMesh(*read, mesh);
  }
}

INSTANTIATE_TEST_SUITE_P(Formats, RoundTripTest, ::testing::Values("obj", "ply", "off", "stl"));

TEST(MeshIoTest, UnreferencedVerticesSurviveIndexedFormats) {
  Mesh mesh = ThreeTrianglesOnOneEdge();
  mesh.vertices.conservativeResize(6, 3);
  mesh.vertices.row(5) << 7, 8, 9;  // referenced by no face
  for (const std::string ext : {"obj", "ply", "off"}) {
    SCOPED_TRACE(ext);
    const fs::path path = TempPath("unreferenced." + ext);
    ASSERT_TRUE(WriteMesh(path, mesh).ok());
    absl::StatusOr<Mesh> read = ReadMesh(path);
    ASSERT_TRUE(read.ok()) << read.status();
    ExpectSameMesh(*read, mesh);
  }
}

TEST(MeshIoTest, StlMergesEqualPositionsInFirstAppearanceOrderAndSkipsCollapsedTriangles) {
  // Vertices 0 and 3 are at the same position; vertex 4 is first used before 2;
  // face 2 repeats a vertex and cannot be expressed in STL's merged form.
  const Mesh mesh =
      MakeMesh({0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 1, 0}, {0, 1, 4, 3, 2, 1, 0, 0, 1, 1, 4, 2});
  const fs::path path = TempPath("merge.stl");
  ASSERT_TRUE(WriteMesh(path, mesh).ok());
  absl::StatusOr<Mesh> read = ReadMesh(path);
  ASSERT_TRUE(read.ok()) << read.status();
  const Mesh expected = MakeMesh({0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0}, {0, 1, 2, 0, 3, 1, 1, 2, 3});
  ExpectSameMesh(*read, expected);
}

TEST(MeshIoTest, ReadsAsciiStl) {
  const fs::path path = TempPath("ascii.stl");
  WriteText(path,
            "solid t\n"
            "facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0 0\n  vertex 0 1 0\n"
            " endloop\nendfacet\n"
            "facet normal 0 0 1\n outer loop\n  vertex 1 0 0\n  vertex 1 1 0\n  vertex 0 1 0\n"
            " endloop\nendfacet\nendsolid t\n");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  ASSERT_TRUE(read.ok()) << read.status();
  ExpectSameMesh(*read, MakeMesh({0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0}, {0, 1, 2, 1, 3, 2}));
}

TEST(MeshIoTest, ObjPolygonsAreFanTriangulatedInFileOrder) {
  const fs::path path = TempPath("poly.obj");
  WriteText(path,
            "# quad, then pentagon, then triangle using negative indices\n"
            "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\n"
            "vn 0 0 1\nvt 0 0\n"
            "f 1 2 3 4\n"
            "f 2/1/1 5/1/1 6/1/1 3/1/1 4/1/1\n"
            "f -1 -2 -3\n");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  ASSERT_TRUE(read.ok()) << read.status();
  EXPECT_EQ(read->num_vertices(), 6);
  Faces expected(6, 3);
  expected << 0, 1, 2, 0, 2, 3, 1, 4, 5, 1, 5, 2, 1, 2, 3, 5, 4, 3;
  EXPECT_EQ(read->faces, expected);
}

TEST(MeshIoTest, OffPolygonsAreFanTriangulated) {
  const fs::path path = TempPath("poly.off");
  WriteText(path, "OFF\n5 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 2 2\n4 0 1 2 3\n3 4 0 1\n");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  ASSERT_TRUE(read.ok()) << read.status();
  Faces expected(3, 3);
  expected << 0, 1, 2, 0, 2, 3, 4, 0, 1;
  EXPECT_EQ(read->faces, expected);
  EXPECT_EQ(read->vertices.row(4), Eigen::RowVector3f(2, 2, 2));
}

TEST(MeshIoTest, ObjReaderRemovesRepeatedCornersWhileOffAndPlyKeepThem) {
  const fs::path obj = TempPath("repeated.obj");
  WriteText(obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 1 1 2\nf 2 4 3 2\n");
  absl::StatusOr<Mesh> read = ReadMesh(obj);
  ASSERT_TRUE(read.ok()) << read.status();
  Faces expected_obj(2, 3);
  expected_obj << 0, 1, 2, 1, 3, 2;
  EXPECT_EQ(read->faces, expected_obj);

  const fs::path off = TempPath("repeated.off");
  WriteText(off, "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 0 1\n");
  const fs::path ply = TempPath("repeated.ply");
  WriteText(ply,
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nproperty float quality\nelement face 2\n"
            "property list uchar int vertex_indices\nend_header\n"
            "0 0 0 1\n1 0 0 1\n0 1 0 1\n3 0 1 2\n3 0 0 1\n");
  Faces expected(2, 3);
  expected << 0, 1, 2, 0, 0, 1;
  for (const fs::path& path : {off, ply}) {
    SCOPED_TRACE(path.string());
    read = ReadMesh(path);
    ASSERT_TRUE(read.ok()) << read.status();
    EXPECT_EQ(read->num_vertices(), 3);
    EXPECT_EQ(read->faces, expected);
  }
}

TEST(MeshIoTest, ObjFaceIndexOutOfRangeIsRejected) {
  const fs::path path = TempPath("bad_index.obj");
  WriteText(path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 9\n");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(read.status().message(), HasSubstr("bad_index.obj"));
  EXPECT_THAT(read.status().message(), HasSubstr("face 1 corner 2 refers to vertex 8"));
}

TEST(MeshIoTest, ExtensionIsCaseInsensitive) {
  const Mesh mesh = ThreeTrianglesOnOneEdge();
  for (const std::string name : {"upper.OBJ", "upper.Ply", "upper.OFF", "upper.STL"}) {
    SCOPED_TRACE(name);
    const fs::path path = TempPath(name);
    ASSERT_TRUE(WriteMesh(path, mesh).ok());
    absl::StatusOr<Mesh> read = ReadMesh(path);
    ASSERT_TRUE(read.ok()) << read.status();
    ExpectSameMesh(*read, mesh);
  }
}

TEST(MeshIoTest, MissingFileIsNotFoundAndNamesTheFile) {
  const fs::path path = TempPath("does_not_exist.obj");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(read.status().message(), HasSubstr(path.string()));
}

TEST(MeshIoTest, UnknownExtensionIsRejectedForReadAndWrite) {
  const fs::path path = TempPath("mesh.glb");
  WriteText(path, "glTF");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(read.status().message(), HasSubstr("mesh.glb"));
  EXPECT_THAT(read.status().message(), HasSubstr(".obj, .ply, .off or .stl"));
  const absl::Status write = WriteMesh(TempPath("mesh.fbx"), ThreeTrianglesOnOneEdge());
  EXPECT_EQ(write.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(write.message(), HasSubstr("mesh.fbx"));
}

TEST(MeshIoTest, UnparsableFileIsInvalidArgument) {
  const fs::path path = TempPath("garbage.ply");
  WriteText(path, "this is not a ply file\n");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(read.status().message(), HasSubstr("garbage.ply"));
  // Caught by ReadMesh's own PLY header check, before OpenMesh's reader.
  EXPECT_THAT(read.status().message(),
              HasSubstr("invalid ply mesh: header line 1: expected 'ply'"));
}

TEST(MeshIoTest, TruncatedBinaryStlIsRejected) {
  const fs::path good = TempPath("full.stl");
  ASSERT_TRUE(WriteMesh(good, TwoTetrahedra()).ok());
  std::ifstream in(good, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const fs::path path = TempPath("truncated.stl");
  WriteText(path, bytes.substr(0, bytes.size() - 20));
  EXPECT_EQ(ReadMesh(path).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(MeshIoTest, FileWithoutFacesIsEmpty) {
  const fs::path path = TempPath("points.obj");
  WriteText(path, "v 0 0 0\nv 1 0 0\nv 0 1 0\n");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(read.status().message(), HasSubstr("points.obj"));
  EXPECT_THAT(read.status().message(), HasSubstr("empty"));
}

TEST(MeshIoTest, OffFaceIndexOutOfRangeIsRejectedWithFaceAndIndex) {
  const fs::path path = TempPath("bad_index.off");
  WriteText(path, "OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 1 7\n");
  absl::StatusOr<Mesh> read = ReadMesh(path);
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(read.status().message(), HasSubstr("bad_index.off"));
  EXPECT_THAT(read.status().message(), HasSubstr("face 1 corner 2 refers to vertex 7"));
}

// ReadMesh checks PLY headers and OFF files before OpenMesh's readers see them: OpenMesh
// 9.0 loops forever on a PLY header without end_header, and its OFF reader spins for
// seconds and allocates gigabytes on a corner count like -112 (fuzz/mesh_fuzzer found
// both; fuzz/regressions/mesh/ holds the inputs). Each rejection names the file and what
// is wrong with it, and returns at once.
struct Rejection {
  std::string name;
  std::string content;
  std::string problem;  // a substring of the message
};

class MeshHeaderRejectionTest : public ::testing::TestWithParam<Rejection> {};

TEST_P(MeshHeaderRejectionTest, IsInvalidArgumentNamingTheFileAndTheProblem) {
  const Rejection& r = GetParam();
  const fs::path path = TempPath(r.name);
  WriteText(path, r.content);
  absl::StatusOr<Mesh> read = ReadMesh(path);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.status().code(), absl::StatusCode::kInvalidArgument);
  const std::string ext = path.extension().string().substr(1);
  EXPECT_THAT(read.status().message(), HasSubstr(path.string() + ": invalid " + ext + " mesh: "));
  EXPECT_THAT(read.status().message(), HasSubstr(r.problem));
}

INSTANTIATE_TEST_SUITE_P(
    Files, MeshHeaderRejectionTest,
    ::testing::Values(
        Rejection{"no_end_header.ply",
                  "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n",
                  "the header ends before end_header"},
        Rejection{"count_not_a_number.ply", "ply\nformat ascii 1.0\nelement vertex x\nend_header\n",
                  "header line 3: expected 'element <name> <count>'"},
        Rejection{"nul_in_format.ply",
                  std::string("ply\nformat binary_little_endian \0\0"
                              "1.0\nend_header\n",
                              49),
                  "header line 2: a byte that is not printable ASCII"},
        Rejection{"corner_without_vertex.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf /3 1 2\n",
                  "line 4: face corner '/3' is not v, v/t, v//n or v/t/n with integer indices"},
        Rejection{"nan_coordinate.obj", "v 0 0 0\nv nan 1 0\nv 0 1 0\nf 1 2 3\n",
                  "line 2: vertex 2 coordinate x is 'nan', not a finite number"},
        Rejection{"inf_coordinate.obj", "# a comment\nv 0 0 0\nv 1 0 0\nv 0 1 -inf\nf 1 2 3\n",
                  "line 4: vertex 3 coordinate z is '-inf', not a finite number"},
        Rejection{"overflowing_coordinate.obj", "v 0 0 0\nv 1 1e999 0\nv 0 1 0\nf 1 2 3\n",
                  "line 2: vertex 2 coordinate y is '1e999', not a finite number"},
        Rejection{"two_coordinates.obj", "v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n",
                  "line 2: vertex 2 has 2 coordinates; a vertex needs x, y and z"},
        Rejection{"two_corners.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n",
                  "line 3: a face needs at least 3 corners, found 2"},
        Rejection{"version_2.ply", "ply\nformat ascii 2.0\nend_header\n",
                  "header line 2: expected 'format ascii|binary_little_endian|binary_big_endian "
                  "1.0'"},
        Rejection{"negative_corner_count.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n-112 0 1 2\n",
                  "line 6: face 0 of 1: expected a corner count 3..3 (the file has 3 vertices), "
                  "found '-112'"},
        Rejection{"huge_corner_count.off",
                  "OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n4000000000 0 1 2\n",
                  "face 0 of 1: expected a corner count 3..4"},
        Rejection{"more_vertices_than_file.off", "OFF\n999999999 1 0\n0 0 0\n1 0 0\n",
                  "vertex 2 of 999999999: expected a number, found the end of the file"},
        Rejection{"more_faces_than_file.off", "OFF\n3 900000000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
                  "face 1 of 900000000: expected a corner count 3..3 (the file has 3 vertices), "
                  "found the end of the file"},
        Rejection{"negative_count.off", "OFF\n-3 1 0\n", "line 2: expected the counts"},
        Rejection{"bad_coordinate.off", "OFF\n3 1 0\n0 0 0\n1 x 0\n0 1 0\n3 0 1 2\n",
                  "line 4: vertex 1 of 3: expected a number, found 'x'"},
        Rejection{"bad_index.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 one 2\n",
                  "face 0 corner 1: expected a vertex index, found 'one'"},
        Rejection{"face_colour.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 255 0 0\n",
                  "line 6: face 0 has more than its 3 corners on its line"},
        Rejection{"binary.off", "OFF BINARY\n", "binary OFF is not supported"},
        Rejection{"four_d.off", "4OFF\n3 1 0\n", "4OFF and nOFF"},
        Rejection{"no_keyword.off", "3 1 0\n0 0 0\n", "line 1: expected '[ST][C][N]OFF'"},
        Rejection{"counts_on_header.off", "OFF 3 1 0\n", "the counts go on the next line"}),
    [](const ::testing::TestParamInfo<Rejection>& info) {
      std::string name = info.param.name;
      for (char& c : name) {
        if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
      }
      return name;
    });

TEST(MeshIoTest, OffWithNormalsOrColoursIsRead) {
  const std::vector<std::pair<std::string, std::string>> files = {
      {"normals.off", "NOFF\n3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n"},
      {"colours.off", "COFF\n3 1 0\n0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2\n"},
  };
  for (const auto& [name, content] : files) {
    SCOPED_TRACE(name);
    const fs::path path = TempPath(name);
    WriteText(path, content);
    absl::StatusOr<Mesh> read = ReadMesh(path);
    ASSERT_TRUE(read.ok()) << read.status();
    EXPECT_EQ(read->num_vertices(), 3);
    EXPECT_EQ(read->num_faces(), 1);
    EXPECT_FLOAT_EQ(read->vertices(1, 0), 1.0f);
    EXPECT_FLOAT_EQ(read->vertices(2, 1), 1.0f);
  }
}

TEST(MeshIoTest, WriteRejectsFaceIndexOutOfRange) {
  Mesh mesh = ThreeTrianglesOnOneEdge();
  mesh.faces(2, 1) = 5;
  const absl::Status status = WriteMesh(TempPath("bad.obj"), mesh);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("face 2 corner 1 refers to vertex 5"));
}

TEST(MeshIoTest, WriteIntoMissingFolderFails) {
  const absl::Status status =
      WriteMesh(TempPath("no_such_folder") / "mesh.obj", ThreeTrianglesOnOneEdge());
  EXPECT_EQ(status.code(), absl::StatusCode::kInternal);
  EXPECT_THAT(status.message(), HasSubstr("no_such_folder"));
}

// The dev-set meshes are the files the evaluation reads: every one must load
// with one vertex per `v` line and one triangle per `f` line, in file order.
TEST(MeshIoSharedTest, ReadsEveryDevMeshWithFileVertexCountAndOrder) {
  RIGLESS_REQUIRE_SHARED();
  const fs::path dir = *rigless::testing::SharedDir() / "eval" / "dev" / "meshes";
  int files = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().extension() != ".obj") continue;
    SCOPED_TRACE(entry.path().string());
    ++files;
    std::ifstream in(entry.path());
    std::string line;
    std::vector<float> first_vertex, last_vertex;
    int v_lines = 0, f_lines = 0;
    while (std::getline(in, line)) {
      if (line.rfind("v ", 0) == 0) {
        std::istringstream fields(line.substr(2));
        std::vector<float> xyz(3);
        fields >> xyz[0] >> xyz[1] >> xyz[2];
        if (v_lines == 0) first_vertex = xyz;
        last_vertex = xyz;
        ++v_lines;
      } else if (line.rfind("f ", 0) == 0) {
        ++f_lines;
      }
    }
    absl::StatusOr<Mesh> mesh = ReadMesh(entry.path());
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    EXPECT_EQ(mesh->num_vertices(), v_lines);
    EXPECT_EQ(mesh->num_faces(), f_lines);
    EXPECT_EQ(mesh->vertices.row(0), Eigen::RowVector3f(first_vertex.data()));
    EXPECT_EQ(mesh->vertices.row(v_lines - 1), Eigen::RowVector3f(last_vertex.data()));
  }
  EXPECT_GT(files, 100);
}

}  // namespace
}  // namespace rigless
