#include "core/codec/draco_codec.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "core/io/mesh_io.h"
#include "draco/compression/encode.h"
#include "draco/core/encoder_buffer.h"
#include "draco/point_cloud/point_cloud.h"
#include "tests/testing/shared_assets.h"
#include "tests/testing/test_meshes.h"

namespace rigless {
namespace {

// A torus (closed, manifold) centred at `centre`, jittered by 1% of its tube
// radius so that no two coordinates repeat.
Mesh Torus(int nu, int nv, float big_r, float small_r, Eigen::Vector3f centre, uint32_t seed) {
  return testing::Jittered(testing::Torus(nu, nv, big_r, small_r, centre), 0.01f * small_r, seed);
}

// Two tori (two components), plus: a fin of three triangles on one edge
// (non-manifold edge), a bowtie (two triangles touching at one vertex), and two
// isolated vertices, one in the middle of the index range and one at the end.
Mesh AwkwardMesh() {
  const Mesh tori = testing::Concat(
      {Torus(24, 12, 1.0f, 0.3f, {0, 0, 0}, 1), Torus(16, 8, 0.5f, 0.1f, {3, 1, 0}, 2)});
  Mesh extra;
  extra.vertices.resize(12, 3);
  extra.vertices << 5, 0, 0, 6, 0, 0, 5.5f, 1, 0, 5.5f, -1, 0, 5.5f, 0, 1,  // fin
      -3, 0, 0,                                                             // isolated
      8, 0, 0, 9, 1, 0, 9, -1, 0, 7, 1, 0.5f, 7, -1, 0.5f,                  // bowtie
      0, 10, 0;                                                             // isolated
  extra.faces.resize(5, 3);
  extra.faces << 0, 1, 2, 1, 0, 3, 0, 1, 4,  // three faces on edge 0-1
      6, 7, 8, 6, 9, 10;                     // two fans meeting at vertex 6
  return testing::Concat({tori, extra});
}

float MaxExtent(const Mesh& m) {
  return (m.vertices.colwise().maxCoeff() - m.vertices.colwise().minCoeff()).maxCoeff();
}

// The round-trip contract: same vertex count and order, identical faces, every
// coordinate within extent / 2^bits (exact when bits == 0).
void ExpectRoundTrip(const Mesh& in, const DracoOptions& options, const std::string& name) {
  absl::StatusOr<std::string> bytes = EncodeDraco(in, options);
  ASSERT_TRUE(bytes.ok()) << name << ": " << bytes.status();
  absl::StatusOr<Mesh> out = DecodeDraco(*bytes);
  ASSERT_TRUE(out.ok()) << name << ": " << out.status();
  ASSERT_EQ(out->num_vertices(), in.num_vertices()) << name;
  ASSERT_EQ(out->num_faces(), in.num_faces()) << name;
  EXPECT_TRUE(out->faces == in.faces) << name << ": faces changed";
  const float bound = options.position_quantization_bits == 0
                          ? 0.0f
                          : MaxExtent(in) / std::ldexp(1.0f, options.position_quantization_bits);
  const float err = (out->vertices - in.vertices).cwiseAbs().maxCoeff();
  EXPECT_LE(err, bound) << name << " at " << options.position_quantization_bits << " bits";
}

TEST(DracoCodecTest, RoundTripKeepsOrderOnMultiComponentNonManifoldMeshWithIsolatedVertices) {
  const Mesh mesh = AwkwardMesh();
  for (int bits : {0, 8, 11, 14, 16, 20}) {
    for (int level : {0, 7, 10}) {
      ExpectRoundTrip(mesh, {.position_quantization_bits = bits, .compression_level = level},
                      "awkward mesh, level " + std::to_string(level));
    }
  }
}

TEST(DracoCodecTest, QuantisationErrorIsHalfAStep) {
  // The bound in the header is E / 2^bits; Draco's rounding gives about half of
  // that. Check that the error is really that small (and not merely under the
  // loose bound) so that the docs' numbers are right.
  const Mesh mesh = Torus(64, 32, 1.0f, 0.4f, {0.3f, -2, 5}, 7);
  const int bits = 11;
  absl::StatusOr<Mesh> out = DecodeDraco(*EncodeDraco(mesh, {.position_quantization_bits = bits}));
  ASSERT_TRUE(out.ok()) << out.status();
  const float step = MaxExtent(mesh) / ((1 << bits) - 1);
  const float err = (out->vertices - mesh.vertices).cwiseAbs().maxCoeff();
  EXPECT_LE(err, 0.5f * step * 1.01f);
  EXPECT_GT(err, 0.25f * step) << "suspiciously exact: is quantisation applied?";
}

TEST(DracoCodecTest, RegularGridsRoundTripAtEveryLevel) {
  // Draco 1.5.5 writes undecodable compressed indices for exact grids like this
  // torus; EncodeDraco must notice and still return bytes that round-trip.
  Mesh grid;
  const int nu = 64, nv = 32;
  grid.vertices.resize(nu * nv, 3);
  grid.faces = testing::Torus(nu, nv, 1.0f, 0.3f, {0, 0, 0}).faces;
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) grid.vertices.row(i * nv + j) << i, j, 0.5f * ((i + j) % 2);
  }
  for (int level = 0; level <= 10; ++level) {
    ExpectRoundTrip(grid, {.compression_level = level}, "grid torus");
  }
}

TEST(DracoCodecTest, RefusesMoreVerticesThanCorners) {
  // Draco's sequential decoder would reject these bytes; the encoder says so.
  Mesh mostly_points = Torus(4, 3, 1.0f, 0.3f, {0, 0, 0}, 0);
  const int corners = 3 * mostly_points.num_faces();
  mostly_points.vertices.conservativeResize(corners + 1, 3);
  mostly_points.vertices.bottomRows(corners + 1 - 12).setZero();
  absl::Status s = EncodeDraco(mostly_points).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("3 vertices per face"), std::string::npos) << s;
  // At exactly 3 × faces it still round-trips.
  mostly_points.vertices.conservativeResize(corners, 3);
  ExpectRoundTrip(mostly_points, {}, "3 vertices per face");
}

TEST(DracoCodecTest, EncodingIsDeterministic) {
  const Mesh mesh = AwkwardMesh();
  EXPECT_EQ(*EncodeDraco(mesh), *EncodeDraco(mesh));
}

TEST(DracoCodecTest, CompressionLevelShrinksTheBytes) {
  // Vertex order as an artist's tool leaves it: scattered, not a perfect grid.
  Mesh mesh = Torus(64, 32, 1.0f, 0.4f, {0, 0, 0}, 3);
  std::vector<int> order(mesh.num_vertices());
  for (int i = 0; i < mesh.num_vertices(); ++i) order[i] = (i * 7919) % mesh.num_vertices();
  Mesh shuffled = mesh;
  for (int i = 0; i < mesh.num_vertices(); ++i)
    shuffled.vertices.row(order[i]) = mesh.vertices.row(i);
  for (int f = 0; f < mesh.num_faces(); ++f) {
    for (int c = 0; c < 3; ++c) shuffled.faces(f, c) = order[mesh.faces(f, c)];
  }
  mesh = shuffled;
  const size_t raw = EncodeDraco(mesh, {.compression_level = 0})->size();
  const size_t packed = EncodeDraco(mesh, {.compression_level = 7})->size();
  EXPECT_LT(packed, raw * 9 / 10) << "compressed face indices not used";
}

TEST(DracoCodecTest, EdgebreakerKeepsTheSurfaceButNotTheOrder) {
  const Mesh mesh = Torus(32, 16, 1.0f, 0.4f, {0, 0, 0}, 5);
  absl::StatusOr<Mesh> out = DecodeDraco(
      *EncodeDraco(mesh, {.position_quantization_bits = 0, .method = DracoMethod::kEdgebreaker}));
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->num_faces(), mesh.num_faces());
  // Same triangles as sets of corner positions (lossless, so exact).
  auto key = [](const Mesh& m, int f) {
    std::array<std::array<float, 3>, 3> corners;
    for (int c = 0; c < 3; ++c) {
      for (int d = 0; d < 3; ++d) corners[c][d] = m.vertices(m.faces(f, c), d);
    }
    std::sort(corners.begin(), corners.end());
    return corners;
  };
  std::vector<std::array<std::array<float, 3>, 3>> a, b;
  for (int f = 0; f < mesh.num_faces(); ++f) {
    a.push_back(key(mesh, f));
    b.push_back(key(*out, f));
  }
  std::sort(a.begin(), a.end());
  std::sort(b.begin(), b.end());
  EXPECT_EQ(a, b);
  EXPECT_FALSE(out->faces == mesh.faces) << "edgebreaker unexpectedly kept the order";
}

TEST(DracoCodecTest, RejectsBadMeshesAndOptions) {
  Mesh empty;
  EXPECT_EQ(EncodeDraco(empty).status().code(), absl::StatusCode::kInvalidArgument);

  Mesh mesh = Torus(8, 4, 1.0f, 0.3f, {0, 0, 0}, 1);
  for (int bits : {-1, 31}) {
    absl::Status s = EncodeDraco(mesh, {.position_quantization_bits = bits}).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find("position_quantization_bits"), std::string::npos) << s;
  }
  for (int level : {-1, 11}) {
    absl::Status s = EncodeDraco(mesh, {.compression_level = level}).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find("compression_level"), std::string::npos) << s;
  }

  Mesh nan = mesh;
  nan.vertices(5, 1) = std::nanf("");
  absl::Status s = EncodeDraco(nan).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("vertex 5"), std::string::npos) << s;

  Mesh bad_index = mesh;
  bad_index.faces(3, 2) = mesh.num_vertices();
  s = EncodeDraco(bad_index).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("face 3"), std::string::npos) << s;

  // Found by fuzz/mesh_fuzzer: finite coordinates whose extent overflows float32 crashed
  // Draco's entropy coder. Quantised encoding refuses them; unquantised float32 encodes.
  Mesh huge = mesh;
  huge.vertices(0, 0) = -2e38f;
  huge.vertices(1, 0) = 1.7e38f;
  s = EncodeDraco(huge).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("extent along x overflows"), std::string::npos) << s;
  absl::StatusOr<std::string> raw = EncodeDraco(huge, {.position_quantization_bits = 0});
  ASSERT_TRUE(raw.ok()) << raw.status();
  absl::StatusOr<Mesh> decoded = DecodeDraco(*raw);
  ASSERT_TRUE(decoded.ok()) << decoded.status();
  EXPECT_EQ(decoded->vertices, huge.vertices);
  // Large but representable extents still quantise.
  huge.vertices(0, 0) = -1e38f;
  huge.vertices(1, 0) = 1e38f;
  EXPECT_TRUE(EncodeDraco(huge).ok());
}

void ExpectRejected(std::string_view bytes, const std::string& what) {
  absl::StatusOr<Mesh> out = DecodeDraco(bytes);
  ASSERT_FALSE(out.ok()) << what << " decoded";
  EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument)
      << what << ": " << out.status();
  EXPECT_NE(out.status().message().find("Draco"), std::string::npos) << out.status();
}

// Damaged input either decodes to a mesh whose faces index its own vertices or
// is rejected as InvalidArgument; nothing else (no crash, no other code).
void ExpectIndexableOrRejected(const absl::StatusOr<Mesh>& out) {
  if (out.ok()) {
    EXPECT_TRUE((out->faces.array() >= 0).all() &&
                (out->faces.array() < out->num_vertices()).all());
  } else {
    EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument) << out.status();
  }
}

TEST(DracoCodecTest, RejectsEmptyRandomAndTruncatedInput) {
  ExpectRejected("", "empty input");
  ExpectRejected("DRACO", "bare magic");
  std::mt19937 rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    std::string noise(1 + rng() % 4096, '\0');
    for (char& c : noise) c = static_cast<char>(rng());
    ExpectRejected(noise, "random bytes");
  }
  for (DracoMethod method : {DracoMethod::kSequential, DracoMethod::kEdgebreaker}) {
    const std::string good = *EncodeDraco(AwkwardMesh(), {.method = method});
    // Every prefix of the bitstream (every header field, every section boundary).
    for (size_t n = 0; n < good.size(); ++n) {
      // Draco may tolerate a missing tail of the entropy-coded data.
      ExpectIndexableOrRejected(DecodeDraco(std::string_view(good).substr(0, n)));
    }
  }
}

TEST(DracoCodecTest, CorruptedBytesNeverCrash) {
  const std::string good = *EncodeDraco(AwkwardMesh());
  std::mt19937 rng(12);
  for (int trial = 0; trial < 2000; ++trial) {
    std::string bad = good;
    const int flips = 1 + rng() % 4;
    for (int k = 0; k < flips; ++k) bad[rng() % bad.size()] ^= static_cast<char>(1 + rng() % 255);
    ExpectIndexableOrRejected(DecodeDraco(bad));
  }
}

TEST(DracoCodecTest, RejectsPointCloud) {
  draco::PointCloud pc;
  pc.set_num_points(3);
  draco::GeometryAttribute position;
  position.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false,
                3 * sizeof(float), 0);
  const int id = pc.AddAttribute(position, true, 3);
  const float xyz[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0};
  pc.attribute(id)->buffer()->Write(0, xyz, sizeof(xyz));
  draco::Encoder encoder;
  draco::EncoderBuffer buffer;
  ASSERT_TRUE(encoder.EncodePointCloudToBuffer(pc, &buffer).ok());
  absl::StatusOr<Mesh> out = DecodeDraco(std::string_view(buffer.data(), buffer.size()));
  ASSERT_FALSE(out.ok());
  EXPECT_EQ(out.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(out.status().message().find("point cloud"), std::string::npos) << out.status();
}

TEST(DracoCodecTest, EveryEvalMeshRoundTrips) {
  RIGLESS_REQUIRE_SHARED();
  const std::filesystem::path dir = *testing::SharedDir() / "eval" / "dev" / "meshes";
  int count = 0;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".obj") continue;
    absl::StatusOr<Mesh> mesh = ReadMesh(entry.path());
    ASSERT_TRUE(mesh.ok()) << mesh.status();
    for (int bits : {11, 14, 16}) {
      ExpectRoundTrip(*mesh, {.position_quantization_bits = bits}, entry.path().filename());
    }
    ++count;
  }
  EXPECT_GT(count, 0) << "no .obj files in " << dir;
}

}  // namespace
}  // namespace rigless
